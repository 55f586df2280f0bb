//! The screen's tiles: [`TileGrid`] (square tiles in row-major order, the last row and column
//! partial) and [`TileRect`] (one tile's pixel rectangle), and the stable counting sort that
//! groups `(tile, item)` pairs by tile for triangles and lights alike.

/// The screen's division into square tiles.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TileGrid {
    /// Tile edge in pixels (a multiple of 8).
    pub tile: u32,
    /// Tiles per row.
    pub tiles_x: u32,
    /// Tile rows.
    pub tiles_y: u32,
    /// Target width in pixels.
    pub width: u32,
    /// Target height in pixels.
    pub height: u32,
}

/// The pixels of one tile that lie on the target.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TileRect {
    /// Left pixel column.
    pub x0: i32,
    /// Top pixel row.
    pub y0: i32,
    /// Width in pixels (the tile size, or less at the right border).
    pub w: i32,
    /// Height in pixels (the tile size, or less at the bottom border).
    pub h: i32,
}

impl TileGrid {
    /// The index of the one tile that pixel box `bbox` (`[x0, y0, x1, y1]`, inclusive, on the
    /// target) lies in, or `None` if it spans several.
    #[inline(always)]
    pub fn single_tile(&self, bbox: [i32; 4]) -> Option<u32> {
        let (tx, ty) = (self.tile_of(bbox[0]), self.tile_of(bbox[1]));
        (tx == self.tile_of(bbox[2]) && ty == self.tile_of(bbox[3]))
            .then_some((ty * self.tiles_x as i32 + tx) as u32)
    }

    /// The tile column (or row) of pixel column (or row) `p >= 0`. A shift for power-of-two
    /// tiles (the automatic choice's 32 and 64): an integer division per box corner is a
    /// visible share of binning on million-triangle meshes.
    #[inline(always)]
    pub fn tile_of(&self, p: i32) -> i32 {
        if self.tile.is_power_of_two() {
            p >> self.tile.trailing_zeros()
        } else {
            p / self.tile as i32
        }
    }

    /// The grid for a target (sizes already validated).
    pub fn new(width: u32, height: u32, tile: u32) -> TileGrid {
        TileGrid {
            tile,
            tiles_x: width.div_ceil(tile),
            tiles_y: height.div_ceil(tile),
            width,
            height,
        }
    }

    /// Number of tiles.
    pub fn count(&self) -> usize {
        (self.tiles_x * self.tiles_y) as usize
    }

    /// The on-target rectangle of tile `i` (row-major).
    pub fn rect(&self, i: usize) -> TileRect {
        let tx = (i as u32 % self.tiles_x) * self.tile;
        let ty = (i as u32 / self.tiles_x) * self.tile;
        TileRect {
            x0: tx as i32,
            y0: ty as i32,
            w: self.tile.min(self.width - tx) as i32,
            h: self.tile.min(self.height - ty) as i32,
        }
    }
}

/// Stable counting sort of `(key, value)` pairs by key into CSR form (`start` has `n + 1`
/// offsets into `list`). Shared by the triangle bins and the light bins.
pub fn counting_sort(pairs: &[(u32, u32)], n: usize, start: &mut Vec<u32>, list: &mut Vec<u32>) {
    start.clear();
    start.resize(n + 1, 0);
    for &(k, _) in pairs {
        start[k as usize + 1] += 1;
    }
    // The running sum in a register: written as `start[i + 1] += start[i]`, each step waited
    // for the last one's store: one dependent load per key.
    let mut sum = 0;
    for s in start.iter_mut() {
        sum += *s;
        *s = sum;
    }
    list.clear();
    list.resize(pairs.len(), 0);
    // `start[k]` is key k's running cursor; afterwards it holds key k's end, which is key
    // k + 1's start, so shifting by one slot restores the starts (no scratch allocation).
    for &(k, v) in pairs {
        let f = &mut start[k as usize];
        list[*f as usize] = v;
        *f += 1;
    }
    start.copy_within(0..n, 1);
    start[0] = 0;
}
