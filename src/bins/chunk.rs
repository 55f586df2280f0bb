//! Stage 4, binning: each set-up triangle goes into the bin of every tile it touches, in
//! submission order.
//!
//! The front end runs in parallel over contiguous *chunks* of the input, each with bins of its
//! own; a tile's work list is its bin in chunk 0, then chunk 1, and so on, which is submission
//! order without any merge step. Within a chunk, `(tile, triangle)` pairs are collected in
//! triangle order and then counting-sorted by tile (a stable sort), so every bin is one
//! contiguous slice. All buffers are kept across frames.

use crate::bins::grid::{counting_sort, TileGrid};
use crate::front::setup::{TriAttr, TriSetup};
use crate::limits::CHUNK_LOCAL_BITS;
use crate::stats::FrontStats;

/// A bin entry: `STORED | i` names set-up triangle `i` stored in the chunk (clipped pieces,
/// cut-out and transparent materials); anything else is a source triangle index, set up again
/// in the tile from the vertex phase's snapped vertices. Small triangles, the vast majority of
/// big meshes, then cost 4 bytes in the front end instead of a stored set-up.
pub type TriRef = u32;

/// Tag bit of stored triangles, in [`TriRef`]s and visibility ids.
pub const STORED: u32 = 1 << 31;

/// Visibility id of stored triangle `local` of chunk `chunk`.
#[inline]
pub fn stored_id(chunk: usize, local: u32) -> u32 {
    STORED | ((chunk as u32) << CHUNK_LOCAL_BITS) | local
}

/// The chunk and chunk-local index of a [`stored_id`].
#[inline(always)]
pub(crate) fn stored_parts(id: u32) -> (usize, usize) {
    let id = id & !STORED;
    (
        (id >> CHUNK_LOCAL_BITS) as usize,
        (id & ((1 << CHUNK_LOCAL_BITS) - 1)) as usize,
    )
}

/// One chunk's bins and stored set-up triangles.
#[derive(Default, Debug)]
pub struct ChunkBins {
    /// Stored set-up triangles, rasterizer part.
    pub tris: Vec<TriSetup>,
    /// Stored set-up triangles, attribute part (same index).
    pub attrs: Vec<TriAttr>,
    /// Stored set-up triangles, the transparent pass's sort key ([`crate::front::setup::depth_key`];
    /// same index).
    pub depth_keys: Vec<f32>,
    pairs: Vec<(u32, TriRef)>,
    start: Vec<u32>,
    list: Vec<TriRef>,
    tpairs: Vec<(u32, TriRef)>,
    tstart: Vec<u32>,
    tlist: Vec<TriRef>,
    /// What happened to this chunk's input.
    pub stats: FrontStats,
    /// Flat-shaded frames ([`crate::tile::shade::flat::FlatColors`]): the encoded colour of source triangle
    /// `first + i` at `colors[i]`, written by the front end for every triangle it binned by
    /// reference (other slots hold stale values, never read). Valid only while `has_colors`.
    colors: Vec<u32>,
    /// The chunk's first source triangle (`colors[0]`'s).
    first: u32,
    /// Whether this frame's front end wrote `colors`.
    has_colors: bool,
    /// The source triangles binned by reference whose colours are still to be computed.
    pub(crate) pending: Vec<u32>,
}

/// Appends `(tile, r)` for every tile the triangle touches, skipping tiles of its box that its
/// edges miss (long thin diagonals). `t` is needed only when the box spans several tiles.
///
/// `slack` pixels grow the box the edge test looks at (the tile clipped to the triangle's): 1
/// when samples lie off pixel centres (multisampling; offsets below one pixel stay inside the
/// grown box, and an edge function's maximum over it is at a corner), else 0.
// Out of line: inlining it whole into the front end does not pay; the one-tile case alone is
// inlined, in `ChunkBins::push_source`.
#[inline(never)]
pub(crate) fn bin_tiles(
    pairs: &mut Vec<(u32, TriRef)>,
    bbox: [i32; 4],
    t: Option<&TriSetup>,
    grid: &TileGrid,
    r: TriRef,
    slack: i32,
) -> bool {
    if let Some(tile) = grid.single_tile(bbox) {
        pairs.push((tile, r));
        return true;
    }
    let ts = grid.tile as i32;
    let (tx0, ty0) = (grid.tile_of(bbox[0]), grid.tile_of(bbox[1]));
    let (tx1, ty1) = (grid.tile_of(bbox[2]), grid.tile_of(bbox[3]));
    let before = pairs.len();
    for ty in ty0..=ty1 {
        for tx in tx0..=tx1 {
            let misses = t.is_some_and(|t| {
                let x0 = (tx * ts).max(bbox[0]) - slack;
                let y0 = (ty * ts).max(bbox[1]) - slack;
                let x1 = (tx * ts + ts - 1).min(bbox[2]) + slack;
                let y1 = (ty * ts + ts - 1).min(bbox[3]) + slack;
                (0..3).any(|k| {
                    let e = t.edge_at(k, x0, y0);
                    let (a, b) = (t.a[k] as i64, t.b[k] as i64);
                    e + a.max(0) * ((x1 - x0) as i64) + b.max(0) * ((y1 - y0) as i64) < 0
                })
            });
            if !misses {
                pairs.push(((ty * grid.tiles_x as i32 + tx) as u32, r));
            }
        }
    }
    pairs.len() > before
}

impl ChunkBins {
    /// Makes room for the colours of the source triangles `range` (see [`ChunkBins::color`]),
    /// or, given `false`, marks the chunk as having none this frame.
    pub(crate) fn prepare_colors(&mut self, range: std::ops::Range<usize>, on: bool) {
        self.has_colors = on;
        self.first = range.start as u32;
        if on && self.colors.len() < range.len() {
            self.colors.resize(range.len(), 0);
        }
    }

    /// Records the colour of source triangle `src` (one of the chunk's, binned by reference).
    #[inline(always)]
    pub(crate) fn set_color(&mut self, src: usize, color: u32) {
        if let Some(c) = self.colors.get_mut(src.wrapping_sub(self.first as usize)) {
            *c = color;
        }
    }

    /// The front end's colour of by-reference entry `src`, if this frame has colours.
    #[inline(always)]
    pub(crate) fn color(&self, src: u32) -> Option<u32> {
        if !self.has_colors {
            return None;
        }
        self.colors
            .get(src.wrapping_sub(self.first) as usize)
            .copied()
    }

    /// Empties the chunk, keeping its allocations.
    pub fn clear(&mut self) {
        self.tris.clear();
        self.attrs.clear();
        self.depth_keys.clear();
        self.pairs.clear();
        self.list.clear();
        self.start.clear();
        self.tpairs.clear();
        self.tlist.clear();
        self.tstart.clear();
        self.stats = FrontStats::default();
        self.has_colors = false;
        self.pending.clear();
    }

    /// Stores a set-up triangle and bins it; transparent triangles go to a second set of bins,
    /// drawn after opaque shading. `slack` as in `bin_tiles` (1 when multisampling).
    pub fn push(
        &mut self,
        t: TriSetup,
        a: TriAttr,
        depth_key: f32,
        grid: &TileGrid,
        slack: i32,
        transparent: bool,
    ) {
        let local = self.tris.len() as u32;
        let pairs = if transparent {
            &mut self.tpairs
        } else {
            &mut self.pairs
        };
        if bin_tiles(pairs, t.bbox, Some(&t), grid, STORED | local, slack) {
            self.tris.push(t);
            self.attrs.push(a);
            self.depth_keys.push(depth_key);
        }
    }

    /// Bins source triangle `src` by reference. Its raster set-up (`setup`) is made only when
    /// its box spans several tiles; `slack` as in [`ChunkBins::push`].
    #[inline(always)]
    pub fn push_source(
        &mut self,
        src: u32,
        bbox: [i32; 4],
        grid: &TileGrid,
        slack: i32,
        setup: impl FnOnce() -> TriSetup,
    ) {
        // Most triangles of a dense mesh lie in one tile: that entry is pushed here, inlined
        // into the front end's loop, not through a call.
        if let Some(tile) = grid.single_tile(bbox) {
            self.pairs.push((tile, src));
            return;
        }
        let t = setup();
        bin_tiles(&mut self.pairs, bbox, Some(&t), grid, src, slack);
    }

    /// Sorts the collected pairs into per-tile lists (stable, so submission order holds).
    pub fn finish(&mut self, grid: &TileGrid) {
        // A chunk with no entries of a kind keeps that kind's offsets empty (every bin of it
        // reads as empty) rather than sorting nothing through an offset per tile, twice per
        // chunk and frame (most frames have no transparent triangle).
        if !self.pairs.is_empty() {
            counting_sort(&self.pairs, grid.count(), &mut self.start, &mut self.list);
        }
        if !self.tpairs.is_empty() {
            counting_sort(
                &self.tpairs,
                grid.count(),
                &mut self.tstart,
                &mut self.tlist,
            );
        }
        self.stats.bin_entries = (self.pairs.len() + self.tpairs.len()) as u64;
    }

    /// The transparent triangles binned to tile `tile` (all stored), in submission order.
    #[inline]
    pub fn transparent_bin(&self, tile: usize) -> &[TriRef] {
        match (self.tstart.get(tile), self.tstart.get(tile + 1)) {
            (Some(&a), Some(&b)) => &self.tlist[a as usize..b as usize],
            _ => &[],
        }
    }

    /// The opaque triangles binned to tile `tile`, in submission order.
    #[inline]
    pub fn bin(&self, tile: usize) -> &[TriRef] {
        match (self.start.get(tile), self.start.get(tile + 1)) {
            (Some(&a), Some(&b)) => &self.list[a as usize..b as usize],
            _ => &[],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::front::setup::{setup_triangle, SetupVertex};
    use crate::front::viewport::{ScreenVertex, Viewport};

    fn px_tri(vp: &Viewport, p: [(f32, f32); 3]) -> TriSetup {
        let v = [0, 1, 2].map(|i| {
            SetupVertex::original(
                ScreenVertex {
                    x: ((p[i].0 - vp.cx as f32) * 256.0) as i32,
                    y: ((p[i].1 - vp.cy as f32) * 256.0) as i32,
                    z: 0.5,
                    inv_w: 1.0,
                },
                i,
            )
        });
        setup_triangle(v, vp, false, 0, 0).unwrap().0
    }

    #[test]
    fn bins_keep_submission_order_and_skip_missed_tiles() {
        let vp = Viewport::new(64, 64);
        let grid = TileGrid::new(64, 64, 16);
        let mut c = ChunkBins::default();
        // A thin diagonal sliver from the top-left to the bottom-right corner.
        let diag = px_tri(&vp, [(0.0, 0.0), (64.0, 63.0), (63.0, 64.0)]);
        let small = px_tri(&vp, [(1.0, 1.0), (5.0, 1.0), (1.0, 5.0)]);
        c.push(small, TriAttr::default(), 0.0, &grid, 0, false);
        c.push(diag, TriAttr::default(), 0.0, &grid, 0, false);
        c.push(small, TriAttr::default(), 0.0, &grid, 0, false);
        c.finish(&grid);
        assert_eq!(c.bin(0), &[STORED, STORED | 1, STORED | 2]);
        // The diagonal touches the 4 diagonal tiles and their neighbours at most, never the
        // far corners.
        assert_eq!(c.bin(3), &[] as &[u32]);
        assert_eq!(c.bin(12), &[] as &[u32]);
        assert_eq!(c.bin(15), &[STORED | 1]);
        assert_eq!(c.bin(5), &[STORED | 1]);
    }

    #[test]
    fn counting_sort_matches_a_stable_sort() {
        // Keys in 0..n with empty keys, repeats and both ends; then no pairs at all (which
        // must still leave `n + 1` zero offsets); buffers reused from the last call.
        let (mut start, mut list) = (vec![7; 3], vec![9; 40]);
        let mut seed = 12345u32;
        for (n, count) in [(1usize, 5usize), (9, 0), (37, 200), (2041, 700), (3, 1)] {
            let pairs: Vec<(u32, u32)> = (0..count as u32)
                .map(|v| {
                    seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                    ((seed >> 8) % n as u32, v)
                })
                .collect();
            counting_sort(&pairs, n, &mut start, &mut list);
            let mut sorted = pairs.clone();
            sorted.sort_by_key(|&(k, _)| k);
            assert_eq!(start.len(), n + 1);
            assert_eq!(list, sorted.iter().map(|&(_, v)| v).collect::<Vec<_>>());
            for k in 0..n {
                let want: Vec<u32> = sorted
                    .iter()
                    .filter(|p| p.0 == k as u32)
                    .map(|p| p.1)
                    .collect();
                assert_eq!(
                    &list[start[k] as usize..start[k + 1] as usize],
                    &want[..],
                    "key {k}"
                );
            }
        }
    }
}
