//! Windows into the caller's buffers: a [`TileWindow`] is one tile's rows of a target buffer,
//! with the target's row stride, borrowed exclusively; a [`TileTarget`] holds a tile's colour
//! and depth windows. The windows of one target are disjoint, so each tile can be written by a
//! different thread without locks.

use crate::bins::grid::TileGrid;

/// One tile's window of a target buffer: `height` rows of `width` pixels, `stride` apart,
/// borrowed exclusively. [`split_target`] hands out one per tile; the windows of a target are
/// disjoint, so each can go to a different thread like the `&mut [T]` it stands for.
///
/// A list of per-row slices would do the same without `unsafe`, but building it is serial
/// work before the tile phase can start, one slice per row of every tile (32,400 at 1920×1080
/// with 64-pixel tiles): a visible share of a small scene's frame.
pub struct TileWindow<'a, T> {
    pub(crate) ptr: std::ptr::NonNull<T>,
    width: usize,
    height: usize,
    pub(crate) stride: usize,
    _borrow: std::marker::PhantomData<&'a mut [T]>,
}

// SAFETY: a window is the only handle to its pixels for its lifetime `'a` (`split_target`
// borrows the whole buffer mutably for `'a` and gives out disjoint windows), so sending one to
// another thread is sending a `&'a mut` to those pixels, which `T: Send` allows.
unsafe impl<T: Send> Send for TileWindow<'_, T> {}

impl<'a, T> TileWindow<'a, T> {
    #[cfg(test)]
    /// Pixels per row.
    pub fn width(&self) -> usize {
        self.width
    }

    #[cfg(test)]
    /// Number of rows.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Row `y` of the window. Panics if `y >= height()`.
    pub fn row(&mut self, y: usize) -> &mut [T] {
        assert!(y < self.height, "row {y} of a {}-row tile", self.height);
        // SAFETY: row `y < height` lies inside the buffer (checked when the window was made),
        // belongs to no other window, and `&mut self` keeps this the only live borrow of it.
        unsafe {
            std::slice::from_raw_parts_mut(self.ptr.as_ptr().add(y * self.stride), self.width)
        }
    }

    /// Row `y` of the window, or `None` past its last row.
    pub fn get_mut(&mut self, y: usize) -> Option<&mut [T]> {
        (y < self.height).then(|| self.row(y))
    }

    /// Sets every pixel of the window to `v`. A window of a common tile width gets an
    /// unrolled store per row: through `[T]::fill`, whose loop handles any length, the fill of
    /// an empty tile runs many more instructions.
    #[inline(always)]
    pub fn fill(&mut self, v: T)
    where
        T: Copy,
    {
        match self.width {
            8 => self.fill_rows::<8>(v),
            16 => self.fill_rows::<16>(v),
            32 => self.fill_rows::<32>(v),
            48 => self.fill_rows::<48>(v),
            64 => self.fill_rows::<64>(v),
            128 => self.fill_rows::<128>(v),
            _ => {
                for row in self.rows() {
                    row.fill(v);
                }
            }
        }
    }

    /// [`TileWindow::fill`] for a window `N` pixels wide.
    #[inline(always)]
    fn fill_rows<const N: usize>(&mut self, v: T)
    where
        T: Copy,
    {
        for row in self.rows() {
            if let Ok(row) = <&mut [T; N]>::try_from(row) {
                for p in row {
                    *p = v;
                }
            }
        }
    }

    /// Asks the CPU to start loading the window's rows into the cache.
    #[inline(always)]
    pub fn prefetch(&self) {
        self.lines(crate::simd::prefetch_ptr);
    }

    /// Calls `hint` with an address in each cache line that holds a byte of the window's rows
    /// (pointer arithmetic only: none is read), row by row, each row's lines in order. (One
    /// line offset at a time down all the rows, with as few instructions, is slower: a tile's
    /// first rows, written first, are then the last to be complete.)
    #[inline(always)]
    pub(crate) fn lines(&self, mut hint: impl FnMut(*const u8)) {
        let bytes = self.width * std::mem::size_of::<T>();
        if bytes == 0 {
            return;
        }
        let base = self.ptr.as_ptr() as *const u8;
        let stride = self.stride * std::mem::size_of::<T>();
        if stride % 64 == 0 {
            // Every row starts as far into a line as the first, so every row spans the same
            // number of lines: one hint per line from an unrolled loop. The general form below
            // spends more on its loop than on its hints.
            let skew = base as usize % 64;
            let first = base.wrapping_sub(skew);
            let h = self.height;
            // Tiles of 8 to 128 pixels, on a line boundary or not.
            match (skew + bytes).div_ceil(64) {
                1 => return line_rows::<1>(first, stride, h, hint),
                2 => return line_rows::<2>(first, stride, h, hint),
                3 => return line_rows::<3>(first, stride, h, hint),
                4 => return line_rows::<4>(first, stride, h, hint),
                5 => return line_rows::<5>(first, stride, h, hint),
                8 => return line_rows::<8>(first, stride, h, hint),
                9 => return line_rows::<9>(first, stride, h, hint),
                _ => {}
            }
        }
        for y in 0..self.height {
            let row = base.wrapping_add(y * stride);
            // Addresses at most a line apart, from the first byte to the last: every line
            // once or (the last) twice, with no per-row arithmetic on the alignment.
            for off in (0..bytes).step_by(64) {
                hint(row.wrapping_add(off));
            }
            hint(row.wrapping_add(bytes - 1));
        }
    }

    /// The rows, top to bottom.
    pub fn rows(&mut self) -> impl Iterator<Item = &mut [T]> + '_ {
        let (ptr, w, stride) = (self.ptr, self.width, self.stride);
        // SAFETY: as in `row`; the rows are disjoint from each other, so handing out all of them
        // at once (each once) under the one `&mut self` borrow aliases nothing.
        (0..self.height).map(move |y| unsafe {
            std::slice::from_raw_parts_mut(ptr.as_ptr().add(y * stride), w)
        })
    }
}

/// Calls `hint` with `LINES` line addresses of each of `rows` rows `stride` bytes apart, the
/// first line at `first`: [`TileWindow::lines`] where every row spans `LINES` lines.
#[inline(always)]
pub(crate) fn line_rows<const LINES: usize>(
    first: *const u8,
    stride: usize,
    rows: usize,
    mut hint: impl FnMut(*const u8),
) {
    for y in 0..rows {
        let row = first.wrapping_add(y * stride);
        for l in 0..LINES {
            hint(row.wrapping_add(l * 64));
        }
    }
}

/// One tile's part of the target.
pub struct TileTarget<'a> {
    /// Tile index (row-major).
    pub index: usize,
    /// Colour: the tile's on-target pixels.
    pub color: TileWindow<'a, [u8; 4]>,
    /// Depth, if the target has depth.
    pub depth: Option<TileWindow<'a, f32>>,
}

impl TileTarget<'_> {
    /// Asks the CPU to start loading the tile's colour and depth rows into the cache.
    #[inline(always)]
    pub fn prefetch(&self) {
        self.color.prefetch();
        if let Some(d) = &self.depth {
            d.prefetch();
        }
    }
}

/// Tile `i`'s window of a `grid.width`-wide image starting at `base`.
///
/// # Safety
/// `base` must point to at least `grid.width * grid.height` pixels, borrowed exclusively for
/// `'a`, and `grid` must be [`TileGrid::new`]'s for that size; at most one window per tile may
/// be live at a time.
pub(crate) unsafe fn window<'a, T>(base: *mut T, grid: &TileGrid, i: usize) -> TileWindow<'a, T> {
    let r = grid.rect(i);
    let w = grid.width as usize;
    TileWindow {
        // SAFETY: `r` is the tile's rect inside the image (`x0 < width`, `y0 < height`), so the
        // offset addresses a pixel of the buffer and the pointer is in bounds and not null. Its
        // rows `y0 .. y0 + h` and columns `x0 .. x0 + w` lie in the buffer and in no other tile.
        ptr: unsafe {
            std::ptr::NonNull::new_unchecked(base.add(r.y0 as usize * w + r.x0 as usize))
        },
        width: r.w as usize,
        height: r.h as usize,
        stride: w,
        _borrow: std::marker::PhantomData,
    }
}
