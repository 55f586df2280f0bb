//! Stage 7, resolve: finished tiles into the caller's framebuffer, and the framebuffer's file
//! formats (PNG colour, raw little-endian f32 depth).
//!
//! The target is split into disjoint per-tile windows up front, so tile workers write their
//! pixels in parallel without locks; a window is a pointer and a stride (see [`TileWindow`]).

use crate::binning::TileGrid;
use crate::error::{invalid, Error, Result};
use crate::limits::MAX_TARGET_DIM;
use std::path::Path;

/// A borrowed render target: RGBA8 colour, and window depth on request.
#[derive(Debug)]
pub struct Target<'a> {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height` RGBA8 pixels, row 0 = top.
    pub color: &'a mut [[u8; 4]],
    /// `width * height` window depths in [0, 1] (1 = nothing drawn), if wanted.
    pub depth: Option<&'a mut [f32]>,
}

/// Checks a target size against the limits without allocating anything.
pub fn validate_size(width: u32, height: u32) -> Result<()> {
    if width == 0 || height == 0 {
        return Err(invalid!("target size {width}x{height} is empty"));
    }
    if width > MAX_TARGET_DIM || height > MAX_TARGET_DIM {
        return Err(invalid!(
            "target size {width}x{height} exceeds the supported {MAX_TARGET_DIM}x{MAX_TARGET_DIM}"
        ));
    }
    Ok(())
}

impl<'a> Target<'a> {
    /// Wraps caller-owned buffers; fails if the sizes disagree or exceed the limits.
    pub fn new(
        width: u32,
        height: u32,
        color: &'a mut [[u8; 4]],
        depth: Option<&'a mut [f32]>,
    ) -> Result<Target<'a>> {
        validate_size(width, height)?;
        let n = width as usize * height as usize;
        if color.len() != n {
            return Err(invalid!(
                "colour buffer has {} pixels, {width}x{height} needs {n}",
                color.len()
            ));
        }
        if let Some(d) = &depth {
            if d.len() != n {
                return Err(invalid!(
                    "depth buffer has {} pixels, {width}x{height} needs {n}",
                    d.len()
                ));
            }
        }
        Ok(Target {
            width,
            height,
            color,
            depth,
        })
    }
}

/// An owned framebuffer: the convenient way to get a [`Target`].
#[derive(Clone, Debug, PartialEq)]
pub struct Framebuffer {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// RGBA8 pixels, row 0 = top.
    pub color: Vec<[u8; 4]>,
    /// Window depth per pixel, if requested.
    pub depth: Option<Vec<f32>>,
}

impl Framebuffer {
    /// Allocates a framebuffer; the size is checked before anything is allocated.
    pub fn new(width: u32, height: u32, with_depth: bool) -> Result<Framebuffer> {
        validate_size(width, height)?;
        let n = width as usize * height as usize;
        Ok(Framebuffer {
            width,
            height,
            color: vec![[0, 0, 0, 255]; n],
            depth: with_depth.then(|| vec![1.0; n]),
        })
    }

    /// Borrows it as a render target.
    pub fn target(&mut self) -> Target<'_> {
        Target {
            width: self.width,
            height: self.height,
            color: &mut self.color,
            depth: self.depth.as_deref_mut(),
        }
    }

    /// Colour of pixel `(x, y)`.
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 4] {
        self.color[(y * self.width + x) as usize]
    }

    /// Writes the colour as an RGB8 PNG (alpha dropped).
    pub fn save_png(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        let rgb: Vec<u8> = self.color.iter().flat_map(|p| [p[0], p[1], p[2]]).collect();
        image::save_buffer(path, &rgb, self.width, self.height, image::ColorType::Rgb8).map_err(
            |e| Error::Image {
                path: path.to_path_buf(),
                message: e.to_string(),
            },
        )
    }

    /// Writes the depth as `width * height` little-endian f32, row 0 = top.
    pub fn save_depth(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        let Some(d) = &self.depth else {
            return Err(invalid!("framebuffer has no depth buffer"));
        };
        let bytes: Vec<u8> = d.iter().flat_map(|v| v.to_le_bytes()).collect();
        std::fs::write(path, bytes).map_err(|e| Error::Io {
            path: path.to_path_buf(),
            source: e,
        })
    }
}

impl Framebuffer {
    /// Reads a render back: colour from a PNG, depth (optional) from raw little-endian f32.
    pub fn load(png: impl AsRef<Path>, depth: Option<&Path>) -> Result<Framebuffer> {
        let png = png.as_ref();
        let bytes = crate::obj::read_regular_file(png, crate::limits::MAX_IMAGE_FILE_BYTES)
            .map_err(|e| Error::Io {
                path: png.to_path_buf(),
                source: e,
            })?;
        let img = image::load_from_memory(&bytes)
            .map_err(|e| Error::Image {
                path: png.to_path_buf(),
                message: e.to_string(),
            })?
            .to_rgba8();
        let (width, height) = img.dimensions();
        validate_size(width, height)?;
        let color: Vec<[u8; 4]> = img.pixels().map(|p| p.0).collect();
        let depth = match depth {
            None => None,
            Some(p) => {
                let n = width as usize * height as usize;
                let b =
                    crate::obj::read_regular_file(p, (n * 4) as u64).map_err(|e| Error::Io {
                        path: p.to_path_buf(),
                        source: e,
                    })?;
                if b.len() != n * 4 {
                    return Err(invalid!(
                        "{}: {} bytes, {width}x{height} f32 needs {}",
                        p.display(),
                        b.len(),
                        n * 4
                    ));
                }
                Some(
                    b.chunks_exact(4)
                        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                        .collect(),
                )
            }
        };
        Ok(Framebuffer {
            width,
            height,
            color,
            depth,
        })
    }
}

/// Writes a pixel mask as an 8-bit gray PNG (255 = set).
pub fn save_mask(path: impl AsRef<Path>, width: u32, height: u32, mask: &[bool]) -> Result<()> {
    let path = path.as_ref();
    let g: Vec<u8> = mask.iter().map(|&m| if m { 255 } else { 0 }).collect();
    image::save_buffer(path, &g, width, height, image::ColorType::L8).map_err(|e| Error::Image {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

/// Reads a mask written by [`save_mask`] (any pixel above 127 is set).
pub fn load_mask(path: impl AsRef<Path>) -> Result<(u32, u32, Vec<bool>)> {
    let path = path.as_ref();
    let bytes =
        crate::obj::read_regular_file(path, crate::limits::MAX_IMAGE_FILE_BYTES).map_err(|e| {
            Error::Io {
                path: path.to_path_buf(),
                source: e,
            }
        })?;
    let img = image::load_from_memory(&bytes)
        .map_err(|e| Error::Image {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?
        .to_luma8();
    let (w, h) = img.dimensions();
    Ok((w, h, img.pixels().map(|p| p.0[0] > 127).collect()))
}

/// One tile's window of a target buffer: `height` rows of `width` pixels, `stride` apart,
/// borrowed exclusively. [`split_target`] hands out one per tile; the windows of a target are
/// disjoint, so each can go to a different thread like the `&mut [T]` it stands for.
///
/// A list of per-row slices would do the same without `unsafe`, but building it is serial
/// work before the tile phase can start: 32,400 slices at 1920x1080 with 64-pixel tiles took
/// 57 µs a frame, 5% of a 12-triangle scene's frame at 2 threads.
pub struct TileWindow<'a, T> {
    ptr: std::ptr::NonNull<T>,
    width: usize,
    height: usize,
    stride: usize,
    _borrow: std::marker::PhantomData<&'a mut [T]>,
}

// SAFETY: a window is the only handle to its pixels for its lifetime `'a` (`split_target`
// borrows the whole buffer mutably for `'a` and gives out disjoint windows), so sending one to
// another thread is sending a `&'a mut` to those pixels, which `T: Send` allows.
unsafe impl<T: Send> Send for TileWindow<'_, T> {}

impl<'a, T> TileWindow<'a, T> {
    /// Pixels per row.
    pub fn width(&self) -> usize {
        self.width
    }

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
    /// unrolled store per row: through `[T]::fill`, whose loop handles any length, a frame of
    /// empty 32-pixel tiles ran twice the instructions.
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
    /// line offset at a time down all the rows, with as few instructions, ran suzanne's and
    /// cube's frames 1.07-1.14 times as long: a tile's first rows, written first, were the last
    /// to be complete.)
    #[inline(always)]
    fn lines(&self, mut hint: impl FnMut(*const u8)) {
        let bytes = self.width * std::mem::size_of::<T>();
        if bytes == 0 {
            return;
        }
        let base = self.ptr.as_ptr() as *const u8;
        let stride = self.stride * std::mem::size_of::<T>();
        if stride % 64 == 0 {
            // Every row starts as far into a line as the first, so every row spans the same
            // number of lines: one hint per line from an unrolled loop. The general form below
            // spends more on its loop than on its hints (suzanne 21.1 against 19.7 M
            // instructions a frame; a frame of empty tiles 1.03-1.22 times as long).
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
fn line_rows<const LINES: usize>(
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
unsafe fn window<'a, T>(base: *mut T, grid: &TileGrid, i: usize) -> TileWindow<'a, T> {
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

/// Splits a target into disjoint per-tile windows, in tile order. Fails when a buffer holds
/// fewer than `width * height` pixels (a `Target` built by hand rather than by
/// [`Target::new`]) or the grid is not the target's size.
pub fn split_target<'a>(t: &'a mut Target<'_>, grid: &TileGrid) -> Result<Vec<TileTarget<'a>>> {
    let mut one = [Share::default()];
    let q = TileQueue::new(t, grid, &mut one)?;
    // A lone taker gets its pieces whole: every tile in one take.
    Ok(q.take(0, grid.count()).into_iter().flatten().collect())
}

/// A target's per-tile windows, each handed out once, to whichever thread asks next: the tile
/// phase's threads take their tiles from one queue as they finish the last, with no list of
/// windows made up front. Each taker has a share of consecutive tiles, which it takes from the
/// front; a taker whose share is used up takes from the back of another's. So a thread's
/// tiles lie together, and a share whose thread is late or slow is still worked off. (Tiles
/// handed out from one shared counter, so that the two threads of a frame wrote neighbouring
/// tiles at once, cost suzanne 10%; presumably the prefetchers fetching the neighbour's
/// lines.) Fails as [`split_target`] does.
pub struct TileQueue<'a, 'q> {
    color: std::ptr::NonNull<[u8; 4]>,
    depth: Option<std::ptr::NonNull<f32>>,
    grid: TileGrid,
    /// Per taker, the tiles of its share not handed out yet: `first | end << 32`.
    shares: &'q [Share],
    _borrow: std::marker::PhantomData<&'a mut [u8]>,
}

// SAFETY: the queue hands out each tile's windows at most once (a tile leaves its share's
// range, which only shrinks, in the one `fetch_update` that hands it out; the shares are
// disjoint and borrowed exclusively by this queue), so threads that share the queue hold
// disjoint pixels; the windows themselves are `Send` (see `TileWindow`).
unsafe impl Sync for TileQueue<'_, '_> {}
// SAFETY: as for `Sync`: moving the queue moves only the right to take windows.
unsafe impl Send for TileQueue<'_, '_> {}

impl<'a, 'q> TileQueue<'a, 'q> {
    /// The queue of `t`'s tiles on `grid`, for `shares.len()` takers (at least one), whose
    /// counters it keeps in `shares`.
    pub fn new(
        t: &'a mut Target<'_>,
        grid: &TileGrid,
        shares: &'q mut [Share],
    ) -> Result<TileQueue<'a, 'q>> {
        let Some(n) = (t.width as usize).checked_mul(t.height as usize) else {
            return Err(invalid!("target size {}x{} overflows", t.width, t.height));
        };
        // Rebuilt rather than trusted: the windows' bounds come from the grid's rects.
        if grid.tile == 0 || *grid != TileGrid::new(t.width, t.height, grid.tile) {
            return Err(invalid!(
                "tile grid {grid:?} does not divide a {}x{} target",
                t.width,
                t.height
            ));
        }
        if t.color.len() < n || t.depth.as_ref().is_some_and(|d| d.len() < n) {
            return Err(invalid!(
                "target buffers hold {} colour and {:?} depth pixels, {}x{} needs {n}",
                t.color.len(),
                t.depth.as_ref().map(|d| d.len()),
                t.width,
                t.height
            ));
        }
        let count = grid.count() as u64;
        if shares.is_empty() || count >= 1 << 32 {
            return Err(invalid!(
                "{count} tiles for {} takers: use 1 or more takers and fewer than 2^32 tiles",
                shares.len()
            ));
        }
        share_out(shares, count as usize);
        Ok(TileQueue {
            color: std::ptr::NonNull::from(&mut t.color[..]).cast(),
            depth: t
                .depth
                .as_deref_mut()
                .map(|d| std::ptr::NonNull::from(d).cast()),
            grid: *grid,
            shares,
            _borrow: std::marker::PhantomData,
        })
    }

    /// For taker `taker`, the windows of up to `n` tiles not handed out yet (at least one): the
    /// next ones of its share, or, once that is used up, the last ones of another's; `None`
    /// once every tile has been handed out.
    pub fn take(
        &self,
        taker: usize,
        n: usize,
    ) -> Option<impl Iterator<Item = TileTarget<'a>> + '_> {
        let tiles = take_share(self.shares, taker, n)?;
        let (color, depth, grid) = (self.color.as_ptr(), self.depth, &self.grid);
        Some(tiles.map(move |index| TileTarget {
            index,
            // SAFETY: both buffers hold `width * height` pixels and are borrowed mutably for
            // `'a` through the target; the grid was checked in `new`; `claim` took the indices
            // `tiles` out of their share for this call alone.
            color: unsafe { window(color, grid, index) },
            depth: depth.map(|d| unsafe { window(d.as_ptr(), grid, index) }),
        }))
    }
}

/// One taker's run of a [`TileQueue`] (or of another stage's items): the first index not taken
/// yet and one past its last, in 128 bytes of their own, so that takers updating their runs do
/// not contend for one cache line (and its prefetched neighbour). At 2 threads that made no
/// measurable difference (medians of 15 paired ratios 0.995–0.998); with many threads taking
/// at once it would.
#[derive(Debug, Default)]
#[repr(align(128))]
pub struct Share(std::sync::atomic::AtomicU64);

/// Deals the indices `0 .. count` (below `2^32`) out to `shares.len()` takers: each share
/// (`first | end << 32`) a run of consecutive ones, in taker order.
pub(crate) fn share_out(shares: &mut [Share], count: usize) {
    let (m, count) = (shares.len().max(1) as u64, count as u64);
    for (k, s) in shares.iter_mut().enumerate() {
        let k = k as u64;
        *s.0.get_mut() = (k * count / m) | ((k + 1) * count / m) << 32;
    }
}

/// For taker `taker`, up to `n` indices not taken yet from shares dealt by [`share_out`]: the
/// next ones of its own share, or, once that is used up, the last ones of another's (so a
/// taker's indices lie together, and a late taker's share is still worked off); `None` once
/// every index has been taken. Each index is taken once.
pub(crate) fn take_share(
    shares: &[Share],
    taker: usize,
    n: usize,
) -> Option<std::ops::Range<usize>> {
    let m = shares.len();
    (0..m).find_map(|k| claim(&shares[(taker + k) % m].0, n as u64, k != 0, m > 1))
}

/// Takes up to `n` indices out of a share (`first | end << 32`), from its front or its back;
/// `None` if it is empty. With `others` (more than one taker), one at a time from the back,
/// and from the front once at most `2n` are left: the last pieces of a stage are then short,
/// and the takers finish together (2 threads, medians of 13 paired ratios in two runs:
/// suzanne 0.99, spider 0.97, cornell_box_sphere 0.97, transparency_d_tr 0.95–0.99, cube 0.99).
fn claim(
    share: &std::sync::atomic::AtomicU64,
    n: u64,
    back: bool,
    others: bool,
) -> Option<std::ops::Range<usize>> {
    use std::sync::atomic::Ordering::Relaxed;
    let mut got = None;
    let _ = share.fetch_update(Relaxed, Relaxed, |v| {
        let (lo, hi) = (v & 0xffff_ffff, v >> 32);
        if lo >= hi {
            got = None;
            return None;
        }
        let k = if others && (back || hi - lo <= 2 * n) {
            1
        } else {
            n.clamp(1, hi - lo)
        };
        if back {
            got = Some((hi - k, hi));
            Some(lo | (hi - k) << 32)
        } else {
            got = Some((lo, lo + k));
            Some((lo + k) | hi << 32)
        }
    });
    got.map(|(a, b)| a as usize..b as usize)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The row-major index of the tile that holds pixel `(x, y)`: the binner's own answer.
    fn tile_at(grid: &TileGrid, x: usize, y: usize) -> usize {
        let (x, y) = (x as i32, y as i32);
        grid.single_tile([x, y, x, y])
            .expect("a pixel lies in one tile") as usize
    }

    #[test]
    fn windows_partition_the_target() {
        for (w, h, tile) in [
            (64, 64, 64),
            (100, 37, 16),
            (7, 130, 24),
            (1, 1, 8),
            (200, 9, 128),
        ] {
            let grid = TileGrid::new(w, h, tile);
            let n = (w * h) as usize;
            let mut color = vec![[0u8; 4]; n];
            let mut depth = vec![-1.0f32; n];
            let mut t = Target::new(w, h, &mut color, Some(&mut depth)).unwrap();
            let mut tiles = split_target(&mut t, &grid).unwrap();
            assert_eq!(tiles.len(), grid.count());
            for tt in tiles.iter_mut() {
                let r = grid.rect(tt.index);
                assert_eq!(
                    (tt.color.width(), tt.color.height()),
                    (r.w as usize, r.h as usize)
                );
                assert!(tt.color.get_mut(r.h as usize).is_none());
                let id = tt.index as u32 + 1;
                for (y, row) in tt.color.rows().enumerate() {
                    for (x, p) in row.iter_mut().enumerate() {
                        // Several writes per pixel would leave a sum, not the id.
                        let v = u32::from_le_bytes(*p) + id;
                        *p = v.to_le_bytes();
                        assert!(x < r.w as usize && y < r.h as usize);
                    }
                }
                let d = tt.depth.as_mut().unwrap();
                for y in 0..d.height() {
                    d.row(y).fill(tt.index as f32);
                }
            }
            drop(tiles);
            for y in 0..h as usize {
                for x in 0..w as usize {
                    let (i, at) = (y * w as usize + x, tile_at(&grid, x, y));
                    assert_eq!(
                        u32::from_le_bytes(color[i]),
                        at as u32 + 1,
                        "{w}x{h}/{tile} ({x}, {y})"
                    );
                    assert_eq!(depth[i], at as f32);
                }
            }
        }
    }

    #[test]
    fn shares_hand_out_own_runs_first_then_the_others_backs() {
        let mut shares: Vec<Share> = (0..3).map(|_| Share::default()).collect();
        share_out(&mut shares, 30); // 0..10, 10..20, 20..30
        assert_eq!(take_share(&shares, 1, 3), Some(10..13));
        assert_eq!(take_share(&shares, 1, 3), Some(13..16));
        // Once at most twice the piece is left, one at a time.
        for i in 16..20 {
            assert_eq!(take_share(&shares, 1, 3), Some(i..i + 1), "its run's end");
        }
        // Its run used up, taker 1 takes from the back of taker 2's, one at a time.
        assert_eq!(take_share(&shares, 1, 3), Some(29..30));
        assert_eq!(take_share(&shares, 2, 3), Some(20..23));
        for i in 23..29 {
            assert_eq!(take_share(&shares, 2, 3), Some(i..i + 1));
        }
        // Taker 2's run gone too: both now take the back of taker 0's.
        assert_eq!(take_share(&shares, 2, 5), Some(9..10));
        assert_eq!(take_share(&shares, 1, 5), Some(8..9));
        assert_eq!(take_share(&shares, 0, 3), Some(0..3));
        let rest: Vec<_> = std::iter::from_fn(|| take_share(&shares, 7, 2)).collect();
        assert_eq!(rest, (3..8).rev().map(|i| i..i + 1).collect::<Vec<_>>());
        assert_eq!(take_share(&shares, 0, 1), None);
        // A lone taker gets its pieces whole, to the end.
        let mut one = [Share::default()];
        share_out(&mut one, 10);
        assert_eq!(take_share(&one, 0, 4), Some(0..4));
        assert_eq!(take_share(&one, 0, 4), Some(4..8));
        assert_eq!(take_share(&one, 0, 4), Some(8..10));
        assert_eq!(take_share(&one, 0, 4), None);
        share_out(&mut shares, 0);
        assert_eq!(take_share(&shares, 0, 1), None);
    }

    #[test]
    fn a_queue_gives_every_tile_once_to_racing_takers() {
        let (w, h) = (203, 77);
        for (takers, tile, n) in [(1, 8, 3), (2, 16, 1), (3, 8, 4), (5, 24, 2), (8, 8, 7)] {
            let grid = TileGrid::new(w, h, tile);
            let mut color = vec![[0u8; 4]; (w * h) as usize];
            let mut t = Target::new(w, h, &mut color, None).unwrap();
            let mut shares: Vec<Share> = (0..takers).map(|_| Share::default()).collect();
            let q = TileQueue::new(&mut t, &grid, &mut shares).unwrap();
            // More threads than takers, some with the same taker index: each tile still
            // comes out once, whoever asks.
            let taken = std::sync::Mutex::new(Vec::new());
            std::thread::scope(|s| {
                for k in 0..takers + 2 {
                    let (q, taken) = (&q, &taken);
                    s.spawn(move || {
                        while let Some(tiles) = q.take(k % takers, n) {
                            for mut tt in tiles {
                                for y in 0..tt.color.height() {
                                    for p in tt.color.row(y) {
                                        p[0] += 1;
                                    }
                                }
                                taken.lock().unwrap().push(tt.index);
                            }
                        }
                    });
                }
            });
            let mut taken = taken.into_inner().unwrap();
            taken.sort_unstable();
            assert_eq!(
                taken,
                (0..grid.count()).collect::<Vec<_>>(),
                "{takers} takers"
            );
            assert!(color.iter().all(|p| p[0] == 1), "every pixel written once");
        }
    }

    #[test]
    fn a_queue_needs_a_taker() {
        let mut color = vec![[0u8; 4]; 16 * 16];
        let mut t = Target::new(16, 16, &mut color, None).unwrap();
        assert!(TileQueue::new(&mut t, &TileGrid::new(16, 16, 8), &mut []).is_err());
    }

    #[test]
    fn fill_sets_every_pixel_of_its_window_and_no_other() {
        // Whole tiles of every unrolled width, and the image's partial edge tiles (the
        // general loop).
        for (w, h, tile) in [
            (256, 130, 128),
            (200, 100, 64),
            (100, 50, 48),
            (70, 40, 32),
            (33, 17, 16),
            (17, 9, 8),
        ] {
            let grid = TileGrid::new(w, h, tile);
            let n = (w * h) as usize;
            let mut color = vec![[0u8; 4]; n];
            let mut depth = vec![0.0f32; n];
            let mut t = Target::new(w, h, &mut color, Some(&mut depth)).unwrap();
            for mut tt in split_target(&mut t, &grid).unwrap() {
                let id = tt.index as u32 + 1;
                tt.color.fill(id.to_le_bytes());
                tt.depth.as_mut().unwrap().fill(id as f32);
            }
            for y in 0..h as usize {
                for x in 0..w as usize {
                    let (i, want) = (y * w as usize + x, tile_at(&grid, x, y) as u32 + 1);
                    assert_eq!(
                        u32::from_le_bytes(color[i]),
                        want,
                        "{w}x{h}/{tile} ({x}, {y})"
                    );
                    assert_eq!(depth[i], want as f32, "{w}x{h}/{tile} ({x}, {y})");
                }
            }
        }
    }

    #[test]
    fn prefetch_lines_are_the_lines_of_the_rows() {
        // Colour and depth windows of several widths, at every offset of the buffer into a
        // line, with strides that are and are not whole lines.
        fn check<T: Copy>(fill: T, w: u32, h: u32, tile: u32, skew: usize) {
            let n = (w * h) as usize;
            let size = std::mem::size_of::<T>();
            let mut buf = vec![fill; n + 64];
            let off = buf.as_ptr().align_offset(64) + skew / size;
            let grid = TileGrid::new(w, h, tile);
            let base = buf[off..].as_mut_ptr();
            for i in 0..grid.count() {
                // SAFETY: `buf[off..]` holds at least `w * h` values, `grid` is its grid, and
                // one window is live at a time.
                let win = unsafe { window::<T>(base, &grid, i) };
                let mut hinted = Vec::new();
                win.lines(|p| hinted.push(p as usize / 64));
                let mut want = Vec::new();
                for y in 0..win.height() {
                    let row = win.ptr.as_ptr() as usize + y * win.stride * size;
                    want.extend(row / 64..=(row + win.width() * size - 1) / 64);
                }
                let once = hinted.len() == want.len();
                hinted.dedup();
                assert_eq!(hinted, want, "{w}x{h}/{tile} skew {skew} tile {i}");
                if (w as usize * size) % 64 == 0 {
                    assert!(
                        once,
                        "a line hinted twice: {w}x{h}/{tile} skew {skew} tile {i}"
                    );
                }
            }
        }
        for skew in [0, 4, 16, 40, 60] {
            for (w, h, tile) in [
                (64, 9, 32),
                (128, 5, 16),
                (1920, 3, 64),
                (100, 7, 24),
                (37, 2, 8),
                (96, 4, 24),
                (96, 3, 40),
            ] {
                check([0u8; 4], w, h, tile, skew);
                check(0.0f32, w, h, tile, skew);
            }
            check([0u8; 4], 1024, 2, 128, skew);
        }
    }

    #[test]
    fn split_target_checks_the_grid_and_the_buffers() {
        let mut color = vec![[0u8; 4]; 40 * 30];
        let mut t = Target::new(40, 30, &mut color, None).unwrap();
        assert!(split_target(&mut t, &TileGrid::new(40, 31, 8)).is_err());
        let mut wide = TileGrid::new(40, 30, 8);
        wide.tiles_x += 1;
        assert!(
            split_target(&mut t, &wide).is_err(),
            "a tile past the right edge"
        );
        let zero = TileGrid {
            tile: 0,
            ..TileGrid::new(40, 30, 8)
        };
        assert!(split_target(&mut t, &zero).is_err());
        assert_eq!(
            split_target(&mut t, &TileGrid::new(40, 30, 8))
                .unwrap()
                .len(),
            20
        );
        t.height = 31;
        assert!(
            split_target(&mut t, &TileGrid::new(40, 31, 8)).is_err(),
            "short colour"
        );
    }

    #[test]
    #[should_panic(expected = "row 8 of a 8-row tile")]
    fn a_row_past_the_window_panics() {
        let mut color = vec![[0u8; 4]; 16 * 16];
        let mut t = Target::new(16, 16, &mut color, None).unwrap();
        let mut tiles = split_target(&mut t, &TileGrid::new(16, 16, 8)).unwrap();
        tiles[3].color.row(8);
    }
}
