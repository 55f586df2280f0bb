//! Stage 4, binning: each set-up triangle goes into the bin of every tile it touches, in
//! submission order.
//!
//! The front end runs in parallel over contiguous *chunks* of the input, each with bins of its
//! own; a tile's work list is its bin in chunk 0, then chunk 1, and so on, which is submission
//! order without any merge step. Within a chunk, `(tile, triangle)` pairs are collected in
//! triangle order and then counting-sorted by tile (a stable sort), so every bin is one
//! contiguous slice. All buffers are kept across frames.

use crate::limits::CHUNK_LOCAL_BITS;
use crate::raster::{NothingHidden, Occlusion};
use crate::scene::Scene;
use crate::setup::{
    attr_from_corners, classify_binned, raster_setup, setup8, source_corners, Corners8, Setup8,
    TriAttr, TriSetup,
};
use crate::simd::F8;
use crate::vertex::{Vertices, Viewport};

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
    /// tiles (the default 64), which are most: an integer division per box corner was a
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

/// Counters of what the front end did with the input (summed over chunks).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FrontStats {
    /// Input triangles.
    pub input: u64,
    /// Dropped for an out-of-range vertex index.
    pub invalid: u64,
    /// Dropped for NaN/Inf coordinates.
    pub nonfinite: u64,
    /// Entirely outside one clip plane.
    pub culled_outside: u64,
    /// Needed clipping.
    pub clipped: u64,
    /// Zero area after snapping.
    pub degenerate: u64,
    /// Back faces (with culling on).
    pub backface: u64,
    /// No pixel centre inside the bounding box.
    pub no_samples: u64,
    /// A box of at most 2 × 2 pixels whose centres the edges all miss (a triangle finer than
    /// the pixel grid): dropped, not binned. Counted only where the frame drops them (pixel
    /// centre sampling, not [`Renderer::partial_mask`](crate::Renderer::partial_mask), which
    /// looks at edges near samples).
    pub uncovered: u64,
    /// Set-up triangles produced (clipping may make several of one input).
    pub setup: u64,
    /// Bin entries (triangle × tile).
    pub bin_entries: u64,
}

impl std::ops::AddAssign for FrontStats {
    fn add_assign(&mut self, o: FrontStats) {
        self.input += o.input;
        self.invalid += o.invalid;
        self.nonfinite += o.nonfinite;
        self.culled_outside += o.culled_outside;
        self.clipped += o.clipped;
        self.degenerate += o.degenerate;
        self.backface += o.backface;
        self.no_samples += o.no_samples;
        self.uncovered += o.uncovered;
        self.setup += o.setup;
        self.bin_entries += o.bin_entries;
    }
}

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
fn stored_parts(id: u32) -> (usize, usize) {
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
    /// Stored set-up triangles, the transparent pass's sort key ([`crate::setup::depth_key`];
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
    /// Flat-shaded frames ([`crate::shade::FlatColors`]): the encoded colour of source triangle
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
// Out of line: inlined whole into the front end it had not paid (an earlier stop's
// measurement); the one-tile case alone is, in `ChunkBins::push_source`.
#[inline(never)]
fn bin_tiles(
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

/// Everything needed to turn a bin entry or a visibility id back into a set-up triangle.
#[derive(Clone, Copy)]
pub struct FrameTris<'a> {
    /// The frame's chunks.
    pub chunks: &'a [ChunkBins],
    /// The scene.
    pub scene: &'a Scene,
    /// The vertex phase's output.
    pub verts: &'a Vertices,
    /// The viewport.
    pub vp: Viewport,
    /// Sample position relative to pixel centres, in sub-pixel units (`[0, 0]` without
    /// multisampling): every set-up this hands out is [shifted](TriSetup::shifted) by it.
    pub shift: [i32; 2],
}

impl<'a> FrameTris<'a> {
    /// The same triangles sampled at `shift` from pixel centres.
    pub fn with_shift(&self, shift: [i32; 2]) -> FrameTris<'a> {
        FrameTris { shift, ..*self }
    }

    #[inline]
    fn shift_setup(&self, t: TriSetup) -> TriSetup {
        match self.shift {
            [0, 0] => t,
            [dx, dy] => t.shifted(dx, dy),
        }
    }

    #[inline]
    fn shift_attr(&self, a: TriAttr) -> TriAttr {
        match self.shift {
            [0, 0] => a,
            [dx, dy] => a.shifted(dx, dy, self.vp.one),
        }
    }

    /// A reference point of [`FrameTris::attr`]'s planes, `(x_ref, y_ref)`, moved to this
    /// frame's sample position as `attr` moves it.
    #[inline(always)]
    pub(crate) fn shift_ref(&self, x_ref: f32, y_ref: f32) -> (f32, f32) {
        let a = self.shift_attr(TriAttr {
            x_ref,
            y_ref,
            ..TriAttr::default()
        });
        (a.x_ref, a.y_ref)
    }

    /// Stored triangle `local` of chunk `chunk` (a transparent one, say): set-up and attributes.
    #[inline]
    pub fn stored(&self, chunk: usize, local: u32) -> Option<(TriSetup, TriAttr)> {
        let c = self.chunks.get(chunk)?;
        let (t, a) = (*c.tris.get(local as usize)?, *c.attrs.get(local as usize)?);
        Some((self.shift_setup(t), self.shift_attr(a)))
    }

    /// The raster set-up and visibility id of bin entry `r` of chunk `chunk`.
    #[inline(always)]
    pub fn setup(&self, chunk: usize, r: TriRef) -> Option<(TriSetup, u32)> {
        self.setup_before(chunk, r, &NothingHidden)
    }

    /// [`FrameTris::setup`], or `None` without setting it up when `bound` shows that the
    /// triangle lies wholly behind what the tile holds where it could draw.
    #[inline(always)]
    pub(crate) fn setup_before(
        &self,
        chunk: usize,
        r: TriRef,
        bound: &impl Occlusion,
    ) -> Option<(TriSetup, u32)> {
        if r & STORED != 0 {
            let local = r & !STORED;
            let t = *self.chunks.get(chunk)?.tris.get(local as usize)?;
            if bound.hides(t.zmin) || bound.hides_box(t.zmin, t.bbox) {
                return None;
            }
            Some((self.shift_setup(t), stored_id(chunk, local)))
        } else {
            let t = self.scene.triangles.get(r as usize)?;
            let sv = source_corners(&self.verts.screen, t)?;
            let zmin = sv[0].s.z.min(sv[1].s.z).min(sv[2].s.z);
            if bound.hides(zmin) {
                return None;
            }
            let c = classify_binned(sv, &self.vp);
            if bound.hides_box(zmin, c.bbox) {
                return None;
            }
            Some((self.shift_setup(raster_setup(&c, &self.vp, 0)), r))
        }
    }

    /// Sets up the entries of `refs` (at most eight, the rest are ignored) that are binned by
    /// reference, together ([`setup8`]), for [`FrameTris::setup_in`] to hand out one by one.
    /// Those that `bound` hides are left out before the rest of the set-up: the tile's bound
    /// does not change while a batch is drawn, so each entry gets the answer
    /// [`FrameTris::setup_before`] would give it.
    #[inline(always)]
    pub(crate) fn setup8<F: F8>(&self, refs: &[TriRef], bound: &impl Occlusion) -> Setup8 {
        let mut corners = Corners8::default();
        let mut set = 0u32;
        let screen = &self.verts.screen;
        for (l, &r) in refs.iter().enumerate().take(8) {
            // A stored entry (`STORED` is the top bit, past any index) or a bad index leaves its
            // lane unset, for `setup_in` to pass on to `setup_before`.
            let Some(t) = self.scene.triangles.get(r as usize) else {
                continue;
            };
            if let (Some(a), Some(b), Some(c)) = (
                screen.get(t[0] as usize),
                screen.get(t[1] as usize),
                screen.get(t[2] as usize),
            ) {
                corners.set(0, l, a);
                corners.set(1, l, b);
                corners.set(2, l, c);
                set |= 1 << l;
            }
        }
        setup8::<F>(&corners, set, &self.vp, bound.near(), |_, zmin, bbox| {
            bound.hides(zmin) || bound.hides_box(zmin, bbox)
        })
    }

    /// What [`FrameTris::setup_before`] answers for entry `r`, lane `l` of the entries that
    /// `batch` was made from (with the same bound): taken from the batch where it decided the
    /// lane.
    #[inline(always)]
    pub(crate) fn setup_in(
        &self,
        chunk: usize,
        batch: &Setup8,
        l: usize,
        r: TriRef,
        bound: &impl Occlusion,
    ) -> Option<(TriSetup, u32)> {
        if !batch.handled(l) {
            return self.setup_before(chunk, r, bound);
        }
        batch.lane(l).map(|t| (self.shift_setup(t), r))
    }

    /// Starts loading what [`FrameTris::setup`] of entry `r` will read.
    #[inline(always)]
    pub fn prefetch(&self, chunk: usize, r: TriRef) {
        if r & STORED != 0 {
            if let Some(t) = self
                .chunks
                .get(chunk)
                .and_then(|c| c.tris.get((r & !STORED) as usize))
            {
                crate::simd::prefetch(t);
            }
        } else if let Some(t) = self.scene.triangles.get(r as usize) {
            crate::simd::prefetch(t);
            for &i in t {
                if let Some(v) = self.verts.screen.get(i as usize) {
                    crate::simd::prefetch(v);
                }
            }
        }
    }

    /// The attribute set-up of the triangle with visibility id `id`.
    #[inline(always)]
    pub fn attr(&self, id: u32) -> Option<TriAttr> {
        if id & STORED != 0 {
            let (chunk, local) = stored_parts(id);
            let a = self.chunks.get(chunk)?.attrs.get(local).copied()?;
            Some(self.shift_attr(a))
        } else {
            let t = self.scene.triangles.get(id as usize)?;
            let sv = source_corners(&self.verts.screen, t)?;
            attr_from_corners(sv, &self.vp, id).map(|a| self.shift_attr(a))
        }
    }

    /// The source triangle of visibility id `id`, without the attribute set-up
    /// ([`FrameTris::attr`]'s `src`, for flat shading, which needs no weights).
    #[inline(always)]
    pub fn source(&self, id: u32) -> Option<u32> {
        if id & STORED != 0 {
            let (chunk, local) = stored_parts(id);
            Some(self.chunks.get(chunk)?.attrs.get(local)?.src)
        } else {
            ((id as usize) < self.scene.triangles.len()).then_some(id)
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::setup::{setup_triangle, SetupVertex};
    use crate::vertex::{ScreenVertex, Viewport};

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
