//! Where a frame goes: [`Target`], the caller's RGBA8 colour and optional window depth, and
//! [`Framebuffer`], which owns them, with its file formats (PNG colour, raw little-endian f32
//! depth).
//!
//! The tile phase writes a target through disjoint per-tile windows, handed out tile by tile
//! by the renderer's queue, so tile workers write their pixels in parallel without locks; a
//! window is a pointer and a stride (see
//! [`TileWindow`](crate::tile::window::TileWindow)).

use std::path::Path;

use crate::error::{invalid, Error, Result};
use crate::limits::MAX_TARGET_DIM;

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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bins::grid::TileGrid;
    use crate::renderer::queue::{share_out, split_target, take_share, Share, TileQueue};
    use crate::tile::window::window;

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
