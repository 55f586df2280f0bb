//! Stage 5, rasterization: one tile's bins into its tile-local depth and visibility buffers.
//!
//! A tile worker owns its buffers, so the depth test needs no atomics and no locks. Per
//! triangle the tile walks 8×8 blocks of its bounding box: a block whose corners put it outside
//! an edge is skipped, a block inside all three edges needs no edge test, and the others test
//! 8 pixels at a time with `wide`'s 8-lane integers. A box less than 32 pixels wide is walked
//! in columns of 8 instead, one unaligned group of 8 per row, its edge values stepped down the
//! rows, over only the rows where every edge has a lane of the column inside it; a box of at
//! most 2×2 pixels is tested pixel by pixel. Rows are depth-tested and written without
//! branching on the result, which is as good as random at a column's ends. The visibility
//! buffer keeps the id of the nearest triangle per pixel; its attributes are interpolated once,
//! afterwards, for the winner only (see `gbuffer.rs`).
//!
//! Overflow bound: per tile, an edge that is neither trivially inside nor outside of the
//! triangle's box within the tile has `|value| <= (|a| + |b|) · span`, with `|a|, |b| < 2^22`
//! (guard band, `limits.rs`) and `span <= 128 + 2·7` (tile plus block overhang), so every
//! 32-bit edge value stays below `2^31`.

use wide::{f32x8, i32x8};

use crate::bins::grid::TileRect;
use crate::front::setup::{TriSetup, FLAG_ALPHA_TEST, FLAG_UNORM_DEPTH};
use crate::simd::{F8, I8};

/// Lanes per SIMD step (pixels of one row of a block).
pub const LANES: usize = 8;
/// Visibility id of a pixel no triangle covers.
pub const NO_TRIANGLE: u32 = u32::MAX;

/// Boxes narrower than this many 8-pixel columns are walked column by column.
pub(crate) const COLUMNS: i32 = 4;
pub(crate) const LANE_I: [i32; 8] = [0, 1, 2, 3, 4, 5, 6, 7];

/// How far a column's first and last rows are widened past their f32 estimates
/// ([`walk_column`]): the quotients that bound a column are at most its height (below `2^8`),
/// with a relative error below `2^-21`, so an estimate is within `2^-13` of the exact one and
/// the widened bounds never cut a row with coverage (at worst they keep one without).
pub(crate) const ROW_EPS: f32 = 1.0 / 1024.0;

/// A tile's depth and visibility buffers, `size × size`, row-major, 8 pixels per SIMD group.
#[derive(Clone, Debug)]
pub struct TileRaster {
    pub(crate) size: usize,
    /// Window depth per pixel (1.0 where nothing was drawn).
    pub depth: Vec<f32x8>,
    /// Visibility id per pixel ([`NO_TRIANGLE`] where nothing was drawn), as i32 bit patterns.
    pub vis: Vec<i32x8>,
}

/// Decides per pixel whether an alpha-tested triangle keeps a fragment.
pub trait AlphaTest {
    /// True if the fragment of the triangle with visibility id `id` at `(px, py)` survives.
    fn keep(&self, id: u32, px: i32, py: i32) -> bool;
}

#[cfg(any(test, feature = "oracle"))]
/// For scenes without alpha-tested materials.
pub struct NoAlphaTest;

#[cfg(any(test, feature = "oracle"))]
impl AlphaTest for NoAlphaTest {
    fn keep(&self, _: u32, _: i32, _: i32) -> bool {
        true
    }
}

impl TileRaster {
    /// Buffers for tiles of `size` pixels (rounded up to a multiple of 8).
    pub fn new(size: usize) -> TileRaster {
        let size = size.max(1).next_multiple_of(LANES);
        let groups = size * size / LANES;
        TileRaster {
            size,
            depth: vec![f32x8::splat(1.0); groups],
            vis: vec![i32x8::splat(NO_TRIANGLE as i32); groups],
        }
    }

    /// Tile edge in pixels.
    pub fn size(&self) -> usize {
        self.size
    }

    /// Resets depth to the far plane (window depth 1) and visibility to "none".
    pub fn clear(&mut self) {
        self.clear_to(1.0);
    }

    /// Resets depth to `far` (the depth format's clear value) and visibility to "none".
    pub fn clear_to(&mut self, far: f32) {
        self.clear_values(far, NO_TRIANGLE);
    }

    /// Resets depth to `far` and every visibility entry to `value` (see
    /// [`TileRaster::draw_value_v`] for buffers that hold values other than ids).
    pub(crate) fn clear_values(&mut self, far: f32, value: u32) {
        self.depth.fill(f32x8::splat(far));
        self.vis.fill(i32x8::splat(value as i32));
    }

    /// The farthest depth stored in each 8 × 8 block of the tile-local pixels `[0, w) × [0, h)`
    /// (pixels off it are ignored), into `out` row by row, `size / 8` blocks a row: no fragment
    /// at or behind a block's value can pass `LESS` in it. Stored depths are never NaN.
    #[inline(always)]
    pub(crate) fn block_max_depth<F: F8>(&self, w: usize, h: usize, out: &mut [f32]) {
        let (w, h) = (w.min(self.size), h.min(self.size));
        let gpr = self.size / LANES;
        let (full, rest) = (w / LANES, w % LANES);
        let low = F::splat(f32::NEG_INFINITY);
        // Lanes right of the target's edge hold stale depths: not part of the bound.
        let on_target = F::I::new(LANE_I).cmp_lt(F::I::splat(rest as i32)).to_bits();
        for by in 0..h.div_ceil(LANES) {
            let rows = (h - by * LANES).min(LANES);
            for bx in 0..w.div_ceil(LANES) {
                // The block's groups, `gpr` apart. Taken as one slice, so that no block can
                // miss them all: where one could, the compiler made the loop over a row's
                // blocks a second copy for that case, storing −∞ with AVX masked stores
                // (microcode on AMD before Zen 4; `.ci/run` refuses them).
                let top = by * LANES * gpr + bx;
                let Some(col) = self.depth.get(top..=top + (rows.max(1) - 1) * gpr) else {
                    // Never (the tile's rows are in its buffer): a block of unknown depth
                    // hides nothing.
                    if let Some(o) = out.get_mut(by * gpr + bx) {
                        *o = f32::INFINITY;
                    }
                    continue;
                };
                // A running maximum from −∞ that skips NaN, so none gets into `m`.
                let mut m = low;
                for r in 0..rows {
                    if let Some(d) = col.get(r * gpr) {
                        m = m.max_over(F::new(*d.as_array_ref()));
                    }
                }
                if bx >= full {
                    m = on_target.blend(m, low);
                }
                // A tree of comparisons over the lanes, not a loop over a slice of them: half
                // the instructions of a refresh (mostly at 16 blocks).
                let a = m.to_array();
                let v = above(
                    above(above(a[0], a[1]), above(a[2], a[3])),
                    above(above(a[4], a[5]), above(a[6], a[7])),
                );
                if let Some(o) = out.get_mut(by * gpr + bx) {
                    *o = v;
                }
            }
        }
    }

    /// Depth of tile-local pixel `(x, y)`.
    #[inline]
    pub fn depth_at(&self, x: usize, y: usize) -> f32 {
        self.depth[(y * self.size + x) / LANES].as_array_ref()[x % LANES]
    }

    /// Visibility id of tile-local pixel `(x, y)`.
    #[inline]
    pub fn vis_at(&self, x: usize, y: usize) -> u32 {
        self.vis[(y * self.size + x) / LANES].as_array_ref()[x % LANES] as u32
    }

    /// Sets one tile-local pixel's depth and visibility id (for producers other than the
    /// rasterizer, such as the ray caster).
    #[inline]
    pub fn set(&mut self, x: usize, y: usize, depth: f32, id: u32) {
        let i = y * self.size + x;
        self.depth[i / LANES].as_array_mut()[i % LANES] = depth;
        self.vis[i / LANES].as_array_mut()[i % LANES] = id as i32;
    }

    /// Draws one triangle into the tile: coverage, depth test `LESS`, depth and id write.
    pub fn draw(&mut self, r: &TileRect, t: &TriSetup, id: u32, alpha: &dyn AlphaTest) {
        self.draw_v::<f32x8>(r, t, id, alpha);
    }

    /// [`TileRaster::draw`] in the lanes `F` (the dispatcher's choice, see `simd.rs`).
    #[inline(always)]
    pub(crate) fn draw_v<F: F8>(
        &mut self,
        r: &TileRect,
        t: &TriSetup,
        id: u32,
        alpha: &dyn AlphaTest,
    ) {
        self.draw_value_v::<F>(r, t, id, id, alpha);
    }

    /// [`TileRaster::draw_v`] writing `value` into the visibility buffer where the triangle
    /// wins, in place of its id (`id` still names it to the alpha test). A tile whose every
    /// triangle has one colour keeps the colours themselves there, so that resolving it is a
    /// copy.
    #[inline(always)]
    pub(crate) fn draw_value_v<F: F8>(
        &mut self,
        r: &TileRect,
        t: &TriSetup,
        id: u32,
        value: u32,
        alpha: &dyn AlphaTest,
    ) {
        // No per-lane callback: the lane loop would otherwise stay, empty, in the hot loop.
        self.draw_impl::<F, false>(r, t, id, value, alpha, |_, _| {});
    }

    /// [`TileRaster::draw`], then `on_pass(x, y)` for every tile-local pixel whose fragment
    /// passed (the forward path shades there).
    pub fn draw_each(
        &mut self,
        r: &TileRect,
        t: &TriSetup,
        id: u32,
        alpha: &dyn AlphaTest,
        on_pass: impl FnMut(usize, usize),
    ) {
        self.draw_impl::<f32x8, true>(r, t, id, id, alpha, on_pass);
    }

    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn draw_impl<F: F8, const EACH: bool>(
        &mut self,
        r: &TileRect,
        t: &TriSetup,
        id: u32,
        value: u32,
        alpha: &dyn AlphaTest,
        mut on_pass: impl FnMut(usize, usize),
    ) {
        if r.w as usize > self.size || r.h as usize > self.size {
            return; // a rectangle of another grid: nothing of it is ours
        }
        let Some(clipped) = clip_box(r, t) else {
            return;
        };
        let [bx0, by0, bx1, by1] = clipped;
        // A box of at most 2×2 pixels (most triangles of a big mesh): test the samples one by
        // one. The same integer edges and the same depth arithmetic as the 8-wide walk, so the
        // same result.
        if (bx1 - bx0) <= 1 && (by1 - by0) <= 1 && t.flags & FLAG_ALPHA_TEST == 0 {
            let size = self.size;
            for py in by0..=by1 {
                for px in bx0..=bx1 {
                    if (0..3).any(|k| t.edge_at(k, px, py) < 0) {
                        continue;
                    }
                    let z = t.depth_at(px, py);
                    let (x, y) = ((px - r.x0) as usize, (py - r.y0) as usize);
                    let i = y * size + x;
                    let d = &mut self.depth[i / LANES].as_array_mut()[i % LANES];
                    if z < *d {
                        *d = z;
                        self.vis[i / LANES].as_array_mut()[i % LANES] = value as i32;
                        if EACH {
                            on_pass(x, y);
                        }
                    }
                }
            }
            return;
        }
        let gpr = self.size / LANES;
        let mut write = DepthWrite::<F> {
            depth: &mut self.depth,
            vis: &mut self.vis,
            id_v: F::I::splat(value as i32),
            t,
            id,
            alpha,
        };
        if EACH {
            walk::<F>(
                r,
                t,
                clipped,
                gpr,
                &mut ByClosure(|slot, px0, py, cov, z| {
                    if let Some(pass) = write.write_at(slot * LANES, px0, py, cov, z) {
                        each_lane(pass, slot, gpr, &mut on_pass);
                    }
                }),
            );
        } else if bx1 - bx0 < LANES as i32 {
            // One column, the commonest case: a call of its own keeps it out of the loop below
            // (3.5% fewer instructions on grid_100k).
            let edges = ColumnEdges::new(t, clipped);
            walk_column::<F>(r, t, &edges, clipped, self.size, &mut write);
        } else if bx1 - bx0 < COLUMNS * LANES as i32 {
            // At most 32 pixels wide (most triangles of a mid-sized mesh, and the parts of
            // bigger ones a tile clips): columns of 8 pixels, each one unaligned group per row,
            // where the aligned blocks would often take two. Of limits of 16, 24, 32, 64 px
            // and every width, 32 ran the fewest instructions (callgrind).
            let edges = ColumnEdges::new(t, clipped);
            let mut x = bx0;
            while x <= bx1 {
                let x1 = (x + LANES as i32 - 1).min(bx1);
                walk_column::<F>(r, t, &edges, [x, by0, x1, by1], self.size, &mut write);
                x += LANES as i32;
            }
        } else {
            // A struct, not a closure: its `#[inline(always)]` method is what keeps the AVX2
            // instance inlined into its `#[target_feature]` entry point.
            walk::<F>(r, t, clipped, gpr, &mut write);
        }
    }

    /// Depth-tests a triangle against the tile without writing anything, calling `on_pass(x, y,
    /// z)` for every fragment in front (the transparent pass blends there).
    pub fn test_each(
        &self,
        r: &TileRect,
        t: &TriSetup,
        id: u32,
        alpha: &dyn AlphaTest,
        mut on_pass: impl FnMut(usize, usize, f32),
    ) {
        if r.w as usize > self.size || r.h as usize > self.size {
            return;
        }
        let Some(clipped) = clip_box(r, t) else {
            return;
        };
        let gpr = self.size / LANES;
        let mut rows = ByClosure(|slot, px0, py, cov, z: f32x8| {
            let pass = depth_pass(z, self.depth[slot], cov, t, id, px0, py, alpha);
            if pass.none() {
                return;
            }
            let zs = z.to_array();
            each_lane(pass, slot, gpr, &mut |x, y| on_pass(x, y, zs[x % LANES]));
        });
        walk::<f32x8>(r, t, clipped, gpr, &mut rows);
    }
}

/// What [`walk`] calls for every 8-pixel row group with coverage: `(slot, px0, py, coverage
/// mask, depth)`, `slot` the group's index in the tile buffers, `(px0, py)` its first pixel.
pub(crate) trait Rows<F: F8> {
    fn row(&mut self, slot: usize, px0: i32, py: i32, cov: F::I, z: F);
}

/// A closure as [`Rows`] (the `wide` instance's callers; see [`DepthWrite`] for why the
/// dispatched one is a struct).
pub(crate) struct ByClosure<C>(pub(crate) C);

impl<F: F8, C: FnMut(usize, i32, i32, F::I, F)> Rows<F> for ByClosure<C> {
    #[inline(always)]
    fn row(&mut self, slot: usize, px0: i32, py: i32, cov: F::I, z: F) {
        (self.0)(slot, px0, py, cov, z)
    }
}

/// The depth test `LESS` and the depth and id writes of one triangle.
pub(crate) struct DepthWrite<'a, F: F8> {
    depth: &'a mut [f32x8],
    vis: &'a mut [i32x8],
    id_v: F::I,
    t: &'a TriSetup,
    id: u32,
    alpha: &'a dyn AlphaTest,
}

impl<F: F8> DepthWrite<'_, F> {
    /// Tests and writes the 8 pixels from tile-local pixel index `at` on (a group's start,
    /// `slot · 8`, or, for a column, anywhere in a row with 8 pixels left); the lanes that
    /// passed, if any.
    #[inline(always)]
    fn write_at(&mut self, at: usize, px0: i32, py: i32, cov: F::I, z: F) -> Option<F::I> {
        let (t, id, alpha, id_v) = (self.t, self.id, self.alpha, self.id_v);
        let (d, v) = self.group(at)?;
        let old = F::new(*d);
        let pass = depth_pass(z, old, cov, t, id, px0, py, alpha);
        if pass.none() {
            return None;
        }
        store_passed(d, v, z, id_v, pass);
        Some(pass)
    }

    /// The depth and visibility of the 8 pixels from tile-local pixel index `at` on.
    #[inline(always)]
    fn group(&mut self, at: usize) -> Option<(&mut [f32; LANES], &mut [i32; LANES])> {
        let depth: &mut [f32] = bytemuck::cast_slice_mut(self.depth);
        let vis: &mut [i32] = bytemuck::cast_slice_mut(self.vis);
        let d = depth.get_mut(at..at + LANES)?.try_into().ok()?;
        let v = vis.get_mut(at..at + LANES)?.try_into().ok()?;
        Some((d, v))
    }

    /// [`DepthWrite::write_at`] without branches on the coverage or the depth test
    /// ([`store_blind`]), for the rows of blocks (which skip the rows without coverage
    /// themselves) and of cut-out columns; the other columns' rows call `store_blind`
    /// straight (`walk_column`).
    #[inline(always)]
    fn write_blind(&mut self, at: usize, px0: i32, py: i32, cov: F::I, z: F) {
        if self.t.flags & FLAG_ALPHA_TEST != 0 {
            if cov.any() {
                self.write_at(at, px0, py, cov, z);
            }
            return;
        }
        let id_v = self.id_v;
        if let Some((d, v)) = self.group(at) {
            store_blind(d, v, id_v, cov, z);
        }
    }
}

/// The depth test `LESS` of `z` in the lanes `cov` against `d`, and the depth and id `id_v`
/// stores where it passes, without a branch (on the coverage, the test, or a column's ends,
/// where one mispredicted): where no lane passes they write back what was there.
#[inline(always)]
pub(crate) fn store_blind<F: F8>(
    d: &mut [f32; LANES],
    v: &mut [i32; LANES],
    id_v: F::I,
    cov: F::I,
    z: F,
) {
    let old = F::new(*d);
    let pass = z.cmp_lt(old).to_bits() & cov;
    store_passed(d, v, z, id_v, pass);
}

/// Depth `z` and id `id_v` into the lanes `pass` of `d` and `v`.
#[inline(always)]
pub(crate) fn store_passed<F: F8>(
    d: &mut [f32; LANES],
    v: &mut [i32; LANES],
    z: F,
    id_v: F::I,
    pass: F::I,
) {
    pass.to_bits().blend_into(z, d);
    pass.blend_into(id_v, v);
}

impl<F: F8> Rows<F> for DepthWrite<'_, F> {
    #[inline(always)]
    fn row(&mut self, slot: usize, px0: i32, py: i32, cov: F::I, z: F) {
        self.write_blind(slot * LANES, px0, py, cov, z);
    }
}

/// Lanes that are covered, in front (`LESS`), and kept by the alpha test.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(crate) fn depth_pass<F: F8>(
    z: F,
    old: F,
    cov: F::I,
    t: &TriSetup,
    id: u32,
    px0: i32,
    py: i32,
    alpha: &dyn AlphaTest,
) -> F::I {
    let mut pass = z.cmp_lt(old).to_bits() & cov;
    if t.flags & FLAG_ALPHA_TEST != 0 && pass.any() {
        let mut m = pass.to_array();
        for (l, lane) in m.iter_mut().enumerate() {
            if *lane != 0 && !alpha.keep(id, px0 + l as i32, py) {
                *lane = 0;
            }
        }
        pass = F::I::new(m);
    }
    pass
}

/// Calls `f(x, y)` with the tile-local position of every set lane of group `slot`.
#[inline(always)]
pub(crate) fn each_lane<I: I8>(pass: I, slot: usize, gpr: usize, f: &mut impl FnMut(usize, usize)) {
    let mut bits = pass.move_mask();
    let (y, x0) = (slot / gpr, (slot % gpr) * LANES);
    while bits != 0 {
        let l = bits.trailing_zeros() as usize;
        f(x0 + l, y);
        bits &= bits - 1;
    }
}

/// The triangle's pixel box clipped to the tile, `[x0, y0, x1, y1]` inclusive; `None` if empty.
#[inline(always)]
pub(crate) fn clip_box(r: &TileRect, t: &TriSetup) -> Option<[i32; 4]> {
    let b = [
        t.bbox[0].max(r.x0),
        t.bbox[1].max(r.y0),
        t.bbox[2].min(r.x0 + r.w - 1),
        t.bbox[3].min(r.y0 + r.h - 1),
    ];
    (b[0] <= b[2] && b[1] <= b[3]).then_some(b)
}

/// Visits every 8-pixel row group of the triangle's box within the tile that has coverage
/// ([`Rows::row`]), the tile buffers having `gpr` groups per row.
#[inline(always)]
pub(crate) fn walk<F: F8>(
    r: &TileRect,
    t: &TriSetup,
    clipped: [i32; 4],
    gpr: usize,
    f: &mut impl Rows<F>,
) {
    let [bx0, by0, bx1, by1] = clipped;
    // Edges relative to (bx0, by0); trivially accepted edges become "always 0".
    let (w, h) = ((bx1 - bx0) as i64, (by1 - by0) as i64);
    let mut q = [0i32; 3];
    let mut a = [0i32; 3];
    let mut b = [0i32; 3];
    for k in 0..3 {
        let e = t.edge_at(k, bx0, by0);
        let (ak, bk) = (t.a[k] as i64, t.b[k] as i64);
        if e + ak.max(0) * w + bk.max(0) * h < 0 {
            return;
        }
        if e + ak.min(0) * w + bk.min(0) * h < 0 {
            q[k] = e as i32;
            a[k] = t.a[k];
            b[k] = t.b[k];
        }
    }
    let lane_i = F::I::new(LANE_I);
    let lane_a = [
        lane_i * F::I::splat(a[0]),
        lane_i * F::I::splat(a[1]),
        lane_i * F::I::splat(a[2]),
    ];
    // 8×8 blocks in tile-local coordinates, aligned to the tile.
    let lx0 = (bx0 - r.x0) & !7;
    let ly0 = (by0 - r.y0) & !7;
    let (lx1, ly1) = (bx1 - r.x0, by1 - r.y0);
    let zc = F::splat(t.z.c);
    let zdx = F::splat(t.z.dx);
    let unorm = t.flags & FLAG_UNORM_DEPTH != 0;
    let mut by = ly0;
    while by <= ly1 {
        let j0 = r.y0 + by - by0;
        let row0 = by.max(by0 - r.y0);
        let row1 = (by + 7).min(ly1);
        let mut bx = lx0;
        while bx <= lx1 {
            let i0 = r.x0 + bx - bx0;
            // Block classification from its corners.
            let mut full = true;
            let mut out = false;
            let mut e_blk = [0i32; 3];
            for k in 0..3 {
                let e = q[k] + a[k] * i0 + b[k] * j0;
                let lo = e + a[k].min(0) * 7 + b[k].min(0) * 7;
                let hi = e + a[k].max(0) * 7 + b[k].max(0) * 7;
                out |= hi < 0;
                full &= lo >= 0;
                e_blk[k] = e;
            }
            if !out {
                // Lanes inside the triangle's box (the block may overhang it).
                let px0 = r.x0 + bx;
                let px = F::I::splat(px0) + lane_i;
                let in_box = px.cmp_gt(F::I::splat(bx0 - 1)) & px.cmp_lt(F::I::splat(bx1 + 1));
                // The sign bit outside the box, ORed with the edges (see `walk_column`).
                let out_box = !in_box & F::I::splat(i32::MIN);
                let fx = F::from_i32(px) - F::splat(t.x_ref);
                let zrow = zc + zdx * fx;
                let g = (bx as usize) / LANES;
                // Exclusive, as the columns' rows are.
                for row in row0..row1 + 1 {
                    let cov = if full {
                        in_box
                    } else {
                        let dr = row - by;
                        let e0 = F::I::splat(e_blk[0] + b[0] * dr) + lane_a[0];
                        let e1 = F::I::splat(e_blk[1] + b[1] * dr) + lane_a[1];
                        let e2 = F::I::splat(e_blk[2] + b[2] * dr) + lane_a[2];
                        // All three >= 0 exactly when their OR has no sign bit.
                        (e0 | e1 | e2 | out_box).cmp_gt(F::I::splat(-1))
                    };
                    if cov.none() {
                        continue;
                    }
                    let py = r.y0 + row;
                    let z = row_depth(t, zrow, py as f32, unorm);
                    f.row(row as usize * gpr + g, px0, py, cov, z);
                }
            }
            bx += 8;
        }
        by += 8;
    }
}

/// What the columns of one triangle's box within a tile share ([`walk_column`]): the edges at
/// the box's top-left pixel and the lane steps of those the box needs tested. Set up once per
/// box rather than once per column (a box of a mid-sized triangle is two to four columns);
/// testing an edge that is inside one column but not the whole box changes no lane, since its
/// values there are not negative.
pub(crate) struct ColumnEdges<F: F8> {
    /// The box `[bx0, by0, bx1, by1]`.
    bbox: [i32; 4],
    /// The edges at `(bx0, by0)` (an edge inside the whole box may not fit 32 bits).
    ek: [i64; 3],
    /// `-1` for an edge the box needs tested, `0` for one inside all of it: by the overflow
    /// bound (module comment) the values of a tested edge fit 32 bits within the box, and an
    /// untested one's lanes stay 0, so they are covered.
    test: [i32; 3],
    /// Per lane `lane · a` of the tested edges.
    lane_a: [F::I; 3],
    /// The tested edges' steps from row to row.
    step: [F::I; 3],
}

impl<F: F8> ColumnEdges<F> {
    #[inline(always)]
    fn new(t: &TriSetup, bbox: [i32; 4]) -> ColumnEdges<F> {
        let [bx0, by0, bx1, by1] = bbox;
        let (w, h) = ((bx1 - bx0) as i64, (by1 - by0) as i64);
        let lane_i = F::I::new(LANE_I);
        let mut ek = [0i64; 3];
        let mut test = [0i32; 3];
        let mut lane_a = [F::I::splat(0); 3];
        let mut step = [F::I::splat(0); 3];
        for k in 0..3 {
            let (ak, bk) = (t.a[k] as i64, t.b[k] as i64);
            ek[k] = t.edge_at(k, bx0, by0);
            let tested = ek[k] + ak.min(0) * w + bk.min(0) * h < 0;
            test[k] = -(tested as i32);
            lane_a[k] = lane_i * F::I::splat(t.a[k] & test[k]);
            step[k] = F::I::splat(t.b[k] & test[k]);
        }
        ColumnEdges {
            bbox,
            ek,
            test,
            lane_a,
            step,
        }
    }

    /// The rows `dy_lo..=dy_hi` (from `by0`) of a column, its edges' values `m0` at its best
    /// lane of row 0, where every edge can have a lane inside it (an edge crosses its best
    /// lane's zero between rows `m0 / −b`). One quotient per lane, the first rows' and
    /// (negated) the last rows' at once: `m0 / b − ε` is exactly `−(m0 / −b + ε)`, so the
    /// rounding matches the scalar `ceil(m0 / −b − ε)` and `floor(m0 / −b + ε)` of each edge.
    /// Built here, not with the box: most columns are too short to be bounded (and most boxes
    /// of a big mesh are one column).
    #[inline(always)]
    fn rows(t: &TriSetup, m0: [i64; 3], h: i32) -> (i32, i32) {
        let b = t.b;
        // Lanes 0–2 bound where `b > 0` (an edge that rises down the column: its first row),
        // lanes 4–6 where `b < 0` (one that falls: minus its last row), dividing by `−b` and
        // `b`; the others divide by 1 and are left out.
        let bv = F::I::new([b[0], b[1], b[2], 0, -b[0], -b[1], -b[2], 0]);
        let bounding = bv.cmp_gt(F::I::splat(0));
        let div = F::from_i32(bounding.blend(F::I::splat(0) - bv, F::I::splat(1)));
        let m = m0.map(|v| v as f32);
        let q = F::new([m[0], m[1], m[2], 0.0, m[0], m[1], m[2], 0.0]) / div - F::splat(ROW_EPS);
        // Clamped short of ±(h + 2), which keeps each bound's decision (a first row past `h`,
        // a last one before 0) and its conversion in range.
        let lim = (h + 2) as f32;
        let q = q
            .ceil()
            .clamp_num(F::splat(-lim), F::splat(lim))
            .trunc_int_in_range();
        // Lanes that do not bound: 0 for a first row, −h for a negated last one.
        let pad = F::I::new([0, 0, 0, 0, -h, -h, -h, -h]);
        let r = bounding.blend(q, pad).to_array();
        (r[0].max(r[1]).max(r[2]), -(r[4].max(r[5]).max(r[6])))
    }
}

/// [`walk`] for a column of the box `e.bbox` at most 8 pixels wide: per row one group of 8
/// pixels, starting at the column's left edge (or 8 pixels before the tile's right edge, if
/// that is further left), its edge values stepped from row to row. The same edge values and
/// the same depth arithmetic per pixel as [`walk`], so the same result.
#[inline(always)]
pub(crate) fn walk_column<F: F8>(
    r: &TileRect,
    t: &TriSetup,
    e: &ColumnEdges<F>,
    column: [i32; 4],
    size: usize,
    f: &mut DepthWrite<'_, F>,
) {
    let [bx0, by0, bx1, by1] = column;
    let (w, h) = ((bx1 - bx0) as i64, (by1 - by0) as i64);
    let lx = (bx0 - r.x0).min((size - LANES) as i32).max(0);
    let px0 = r.x0 + lx;
    let lane_i = F::I::new(LANE_I);
    // Rows `dy_lo..=dy_hi` (from `by0`) are the only ones where every edge has a lane of the
    // column inside it: a row outside them has no coverage, so the loop skips it. The top
    // and bottom rows of a column's box are often empty (teapot: 40% of the rows walked).
    let dx = (bx0 - e.bbox[0]) as i64;
    let ek = [
        e.ek[0] + t.a[0] as i64 * dx,
        e.ek[1] + t.a[1] as i64 * dx,
        e.ek[2] + t.a[2] as i64 * dx,
    ];
    let mut out = false;
    let mut m0 = [0i64; 3];
    for k in 0..3 {
        let (ak, bk) = (t.a[k] as i64, t.b[k] as i64);
        // The edge at the column's best lane, row 0.
        m0[k] = ek[k] + ak.max(0) * w;
        out |= m0[k] + bk.max(0) * h < 0;
    }
    // Columns of at most 3 rows walk them all: the bound costs more than it skips there
    // (grid_100k 1.04 with it, 0.93 without, against before the bounds).
    let (dy_lo, dy_hi) = if h >= 3 {
        ColumnEdges::<F>::rows(t, m0, h as i32)
    } else {
        (0, h as i32)
    };
    if out || dy_lo > dy_hi {
        return;
    }
    let mut ev = [F::I::splat(0); 3];
    for k in 0..3 {
        // Lane 0 sits at px0 <= bx0, at most 7 pixels left of the column (see the overflow
        // bound in the module comment).
        let e0 = (ek[k] + t.a[k] as i64 * (px0 - bx0) as i64 + t.b[k] as i64 * dy_lo as i64) as i32;
        ev[k] = F::I::splat(e0 & e.test[k]) + e.lane_a[k];
    }
    let step = e.step;
    let px = F::I::splat(px0) + lane_i;
    // The sign bit in the lanes outside the box, so that one OR with the edges marks them
    // uncovered (an AND with a box mask compiled to a pack and an unpack per row).
    let out_box = !(px.cmp_gt(F::I::splat(bx0 - 1)) & px.cmp_lt(F::I::splat(bx1 + 1)))
        & F::I::splat(i32::MIN);
    let fx = F::from_i32(px) - F::splat(t.x_ref);
    let zrow = F::splat(t.z.c) + F::splat(t.z.dx) * fx;
    let unorm = t.flags & FLAG_UNORM_DEPTH != 0;
    let py0 = by0 + dy_lo;
    // Cut-outs: a loop of their own, through the lane-by-lane alpha test (one merged with
    // the loop below cost spider and suzanne 12% more instructions per frame).
    if t.flags & FLAG_ALPHA_TEST != 0 {
        for py in py0..=by0 + dy_hi {
            let [e0, e1, e2] = ev;
            let cov = (e0 | e1 | e2 | out_box).cmp_gt(F::I::splat(-1));
            let row = (py - r.y0) as usize * size + lx as usize;
            f.write_blind(row, px0, py, cov, row_depth(t, zrow, py as f32, unorm));
            for k in 0..3 {
                ev[k] = ev[k] + step[k];
            }
        }
        return;
    }
    // The tile buffers from the column's first row on (`ColumnRows::walk` cuts them in rows).
    let first = (py0 - r.y0) as usize * size;
    let depth: &mut [f32] = bytemuck::cast_slice_mut(f.depth);
    let vis: &mut [i32] = bytemuck::cast_slice_mut(f.vis);
    let (Some(depth), Some(vis)) = (depth.get_mut(first..), vis.get_mut(first..)) else {
        return;
    };
    let rows = ColumnRows {
        depth,
        vis,
        size,
        lx: lx as usize,
        // Exclusive: an inclusive range's exhaustion flag cost three instructions a row.
        py: py0..by0 + dy_hi + 1,
        id_v: f.id_v,
    };
    // The depth format's rounding decided once per column, not per row.
    if unorm {
        rows.walk::<true>(t, ev, step, out_box, zrow);
    } else {
        rows.walk::<false>(t, ev, step, out_box, zrow);
    }
}

/// The rows [`walk_column`] stores into: from the column's first row on, `size`-wide rows of
/// the tile's depth and visibility, lanes `lx .. lx + 8` of rows `py`.
pub(crate) struct ColumnRows<'a, F: F8> {
    depth: &'a mut [f32],
    vis: &'a mut [i32],
    size: usize,
    lx: usize,
    py: std::ops::Range<i32>,
    id_v: F::I,
}

impl<F: F8> ColumnRows<'_, F> {
    /// The column's rows, its edge values `e` stepped by `step` from row to row, with the
    /// depth rounding of a unorm format where `UNORM`.
    #[inline(always)]
    fn walk<const UNORM: bool>(
        self,
        t: &TriSetup,
        mut e: [F::I; 3],
        step: [F::I; 3],
        out_box: F::I,
        zrow: F,
    ) {
        // The column's rows as exact rows of the tile buffers, so the loop indexes them
        // without a bounds check per row (the column's `lx + 8 <= size` is the same for every
        // row).
        let rows = self.depth.chunks_exact_mut(self.size);
        let rows = rows.zip(self.vis.chunks_exact_mut(self.size));
        let lanes = self.lx..self.lx + LANES;
        // The row as a float, stepped: exact (rows are far below 2^24), and one addition
        // where the conversion took two instructions a row.
        let mut fpy = self.py.start as f32;
        for (_, (d, v)) in self.py.zip(rows) {
            let (Some(d), Some(v)) = (d.get_mut(lanes.clone()), v.get_mut(lanes.clone())) else {
                return;
            };
            let (Ok(d), Ok(v)) = (d.try_into(), v.try_into()) else {
                return;
            };
            let [e0, e1, e2] = e;
            let cov = (e0 | e1 | e2 | out_box).cmp_gt(F::I::splat(-1));
            store_blind(d, v, self.id_v, cov, row_depth(t, zrow, fpy, UNORM));
            for k in 0..3 {
                e[k] = e[k] + step[k];
            }
            fpy += 1.0;
        }
    }
}

/// The depths of 8 pixels of row `fpy` (`py as f32`; a block's or a column's), given the
/// lanes' `c + dx · fx` of the depth plane (`zrow`): [`TriSetup::depth_at`]'s operations in
/// its order, 8 lanes at a time.
#[inline(always)]
pub(crate) fn row_depth<F: F8>(t: &TriSetup, zrow: F, fpy: f32, unorm: bool) -> F {
    let fy = fpy - t.y_ref;
    let z = (zrow + F::splat(t.z.dy * fy)).clamp_num(F::splat(t.zmin), F::splat(t.zmax));
    if unorm {
        z.round()
    } else {
        z
    }
}

/// `b > a ? b : a`: the larger of two numbers (one `maxss`; `f32::max` adds a NaN test).
#[inline(always)]
pub(crate) fn above(a: f32, b: f32) -> f32 {
    if b > a {
        b
    } else {
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::front::setup::{setup_triangle, SetupVertex};
    use crate::front::viewport::{DepthFormat, ScreenVertex, Viewport};
    use crate::tile::depth_bound::{DepthBound, Occlusion};

    fn tri(vp: &Viewport, p: [(f32, f32, f32); 3]) -> TriSetup {
        let v = [0, 1, 2].map(|i| {
            SetupVertex::original(
                ScreenVertex {
                    x: ((p[i].0 - vp.cx as f32) * 256.0).round() as i32,
                    y: ((p[i].1 - vp.cy as f32) * 256.0).round() as i32,
                    z: p[i].2,
                    inv_w: 1.0,
                },
                i,
            )
        });
        setup_triangle(v, vp, false, 0, 0).unwrap().0
    }

    /// The SIMD tile rasterizer agrees with the scalar `covers`/`depth_at` reference.
    #[test]
    fn simd_matches_scalar_reference() {
        let vp = Viewport::new(100, 70);
        let grid = crate::bins::grid::TileGrid::new(100, 70, 32);
        let tris = [
            tri(&vp, [(3.3, 2.7, 0.2), (97.1, 11.9, 0.9), (40.6, 68.2, 0.5)]),
            tri(
                &vp,
                [(50.0, -20.0, 0.1), (120.0, 40.0, 0.3), (10.0, 90.0, 0.7)],
            ),
            tri(
                &vp,
                [(10.25, 10.5, 0.3), (10.25, 60.5, 0.3), (11.0, 30.0, 0.3)],
            ),
        ];
        for (ti, t) in tris.iter().enumerate() {
            for tile in 0..grid.count() {
                let r = grid.rect(tile);
                let mut tr = TileRaster::new(32);
                tr.draw(&r, t, ti as u32, &NoAlphaTest);
                for y in 0..r.h {
                    for x in 0..r.w {
                        let (px, py) = (r.x0 + x, r.y0 + y);
                        let want = t.covers(px, py);
                        let got = tr.vis_at(x as usize, y as usize) == ti as u32;
                        assert_eq!(got, want, "tri {ti} pixel {px},{py}");
                        if want {
                            assert_eq!(tr.depth_at(x as usize, y as usize), t.depth_at(px, py));
                        }
                    }
                }
            }
        }
    }

    /// Scalar reference of a sequence of draws: per pixel the first nearest covering triangle.
    fn reference(r: &TileRect, size: usize, tris: &[TriSetup], far: f32) -> (Vec<f32>, Vec<u32>) {
        let mut depth = vec![far; size * size];
        let mut vis = vec![NO_TRIANGLE; size * size];
        for (id, t) in tris.iter().enumerate() {
            for y in 0..r.h {
                for x in 0..r.w {
                    let (px, py) = (r.x0 + x, r.y0 + y);
                    let i = y as usize * size + x as usize;
                    if t.covers(px, py) && t.depth_at(px, py) < depth[i] {
                        depth[i] = t.depth_at(px, py);
                        vis[i] = id as u32;
                    }
                }
            }
        }
        (depth, vis)
    }

    /// Draws `tris` into every tile of a `w × h` target, for each tile size, in `wide`'s lanes
    /// and (where the CPU has it) AVX2's, and asserts every pixel's depth and id equal the
    /// scalar reference's, both cleared to `far`. True if some pixel was drawn.
    fn assert_tiles_match_reference(
        w: u32,
        h: u32,
        tiles: &[u32],
        tris: &[TriSetup],
        far: f32,
    ) -> bool {
        let mut drawn = false;
        for &tile in tiles {
            let grid = crate::bins::grid::TileGrid::new(w, h, tile);
            for i in 0..grid.count() {
                let r = grid.rect(i);
                let (want_d, want_v) = reference(&r, tile as usize, tris, far);
                drawn |= want_v.iter().any(|&v| v != NO_TRIANGLE);
                let check = |tr: &TileRaster, what: &str| {
                    for y in 0..r.h as usize {
                        for x in 0..r.w as usize {
                            let at = y * tile as usize + x;
                            let (px, py) = (r.x0 + x as i32, r.y0 + y as i32);
                            assert_eq!(tr.vis_at(x, y), want_v[at], "{what} tile {tile} {px},{py}");
                            assert_eq!(
                                tr.depth_at(x, y),
                                want_d[at],
                                "{what} tile {tile} {px},{py}"
                            );
                        }
                    }
                };
                let mut tr = TileRaster::new(tile as usize);
                tr.clear_to(far);
                for (id, t) in tris.iter().enumerate() {
                    tr.draw(&r, t, id as u32, &NoAlphaTest);
                }
                check(&tr, "wide");
                #[cfg(target_arch = "x86_64")]
                if crate::simd::has_avx2() {
                    let mut tr = TileRaster::new(tile as usize);
                    tr.clear_to(far);
                    // SAFETY: the CPU has AVX2 (checked above).
                    unsafe {
                        crate::simd::avx2::run(|| {
                            for (id, t) in tris.iter().enumerate() {
                                tr.draw_v::<crate::simd::avx2::F>(&r, t, id as u32, &NoAlphaTest);
                            }
                        })
                    };
                    check(&tr, "avx2");
                }
            }
        }
        drawn
    }

    /// Overlapping triangles of every box width the tile walks tell apart (1 to 2 pixels,
    /// the 8-pixel columns up to 32, the blocks beyond), at odd sub-pixel positions, against
    /// tiles of 8 to 128 pixels, partial edge tiles included (the column path shifts its group
    /// left there): the buffers equal the scalar reference's, pixel for pixel, in `wide`'s
    /// lanes and in AVX2's.
    #[test]
    fn every_box_width_matches_the_scalar_reference() {
        // Float depth, and a unorm format whose rounding the walks apply per row.
        for depth in [DepthFormat::D32f, DepthFormat::D16] {
            every_box_width_matches_with(depth);
        }
    }

    fn every_box_width_matches_with(depth: DepthFormat) {
        let (w, h) = (150u32, 90u32);
        let vp = Viewport::new(w, h).with_depth(depth, 0.1, 10.0);
        let mut seed = 0x2545_f491_u32;
        let mut rnd = move || {
            seed ^= seed << 13;
            seed ^= seed >> 17;
            seed ^= seed << 5;
            seed as f32 / u32::MAX as f32
        };
        let tris: Vec<TriSetup> = (0..400)
            .filter_map(|i| {
                let span = [1.5, 6.0, 12.0, 20.0, 31.0, 45.0, 80.0][i % 7];
                let (cx, cy) = (
                    rnd() * (w as f32 + 20.0) - 10.0,
                    rnd() * (h as f32 + 20.0) - 10.0,
                );
                let p = [0, 1, 2].map(|_| {
                    let (dx, dy) = ((rnd() - 0.5) * span, (rnd() - 0.5) * span);
                    (cx + dx, cy + dy, 0.05 + 0.9 * rnd())
                });
                let v = [0, 1, 2].map(|i| {
                    SetupVertex::original(
                        ScreenVertex {
                            x: ((p[i].0 - vp.cx as f32) * 256.0).round() as i32 + i as i32 * 37,
                            y: ((p[i].1 - vp.cy as f32) * 256.0).round() as i32 - i as i32 * 11,
                            z: p[i].2,
                            inv_w: 1.0,
                        },
                        i,
                    )
                });
                setup_triangle(v, &vp, false, 0, 0).ok().map(|s| s.0)
            })
            .collect();
        assert!(tris.len() > 250, "{} triangles set up", tris.len());
        let unorm = tris.iter().all(|t| t.flags & FLAG_UNORM_DEPTH != 0);
        assert_eq!(unorm, depth.unorm_scale().is_some(), "{depth:?}");
        let far = depth.clear_value();
        assert!(assert_tiles_match_reference(
            w,
            h,
            &[8, 16, 32, 64, 128],
            &tris,
            far
        ));
    }

    /// Triangles as big as the guard band, one edge across the image and the others thousands
    /// of pixels away: an edge inside a whole column or block is worth far more than 32 bits
    /// there, so the walks must leave it untested. The buffers equal the scalar reference's
    /// for every tile size, in `wide`'s lanes and in AVX2's.
    #[test]
    fn guard_band_triangles_match_the_scalar_reference() {
        let (w, h) = (150u32, 90u32);
        let vp = Viewport::new(w, h);
        let g = crate::limits::GUARD_BAND_PX as f32 - 100.0;
        let tris = [
            tri(&vp, [(-g, 40.3, 0.4), (g, 47.9, 0.6), (-g, g, 0.5)]),
            tri(&vp, [(g, -g, 0.3), (63.7, g, 0.3), (90.2, -g, 0.35)]),
            tri(&vp, [(-g, -g, 0.2), (g, g, 0.7), (-g, g, 0.45)]),
        ];
        assert!(assert_tiles_match_reference(
            w,
            h,
            &[8, 16, 24, 32, 64],
            &tris,
            1.0
        ));
    }

    #[test]
    fn block_bounds_read_only_the_tiles_pixels_on_the_target() {
        let blocks = |r: &TileRaster, w: usize, h: usize| {
            let mut out = [f32::NAN; 4];
            r.block_max_depth::<f32x8>(w, h, &mut out);
            out
        };
        let mut r = TileRaster::new(16);
        r.clear_to(0.25);
        // Off the 13 × 9 rectangle: ignored, however far.
        r.set(13, 0, 0.9, 1);
        r.set(0, 9, 0.9, 1);
        r.set(15, 15, 0.9, 1);
        assert_eq!(blocks(&r, 13, 9), [0.25; 4]);
        // In the last, partial block of a row, and in a whole block.
        r.set(12, 8, 0.5, 1);
        r.set(3, 2, 0.75, 1);
        assert_eq!(blocks(&r, 13, 9), [0.75, 0.25, 0.25, 0.5]);
        assert_eq!(blocks(&r, 16, 16), [0.75, 0.9, 0.9, 0.9]);
        // Reversed-Z stores negated depths.
        r.clear_to(-0.5);
        r.set(9, 7, -0.25, 1);
        assert_eq!(blocks(&r, 16, 16), [-0.5, -0.25, -0.5, -0.5]);
    }

    #[test]
    fn depth_bound_hides_only_what_is_behind_every_block_it_could_touch() {
        let rect = TileRect {
            x0: 32,
            y0: 16,
            w: 16,
            h: 16,
        };
        let mut b = DepthBound::new(1.0, false, &rect);
        let mut r = TileRaster::new(16);
        // A cleared tile hides nothing in front of the far plane.
        assert!(!b.hides(0.99) && !b.hides_box(0.99, [32, 16, 33, 17]));
        r.clear_to(0.5);
        r.set(15, 15, 0.75, 1); // the bottom right block reaches back to 0.75
        for _ in 0..DepthBound::FIRST {
            b.advance::<f32x8>(1, &r);
        }
        assert!(b.hides(0.75) && !b.hides(0.7));
        // Within the top left block: hidden from 0.5 on.
        assert!(b.hides_box(0.5, [32, 16, 36, 20]) && !b.hides_box(0.49, [32, 16, 36, 20]));
        // Touching the bottom right block: needs 0.75; partly off the tile counts the same.
        assert!(!b.hides_box(0.6, [36, 20, 44, 30]) && b.hides_box(0.75, [40, 24, 60, 40]));
        // Off the tile, or wider than 2 × 2 blocks: not hidden by blocks.
        assert!(!b.hides_box(0.6, [0, 0, 8, 8]));
        let wide_rect = TileRect {
            x0: 0,
            y0: 0,
            w: 32,
            h: 32,
        };
        let mut big = DepthBound::new(1.0, false, &wide_rect);
        let mut r32 = TileRaster::new(32);
        r32.clear_to(0.5);
        r32.set(31, 31, 0.75, 1);
        for _ in 0..DepthBound::FIRST {
            big.advance::<f32x8>(1, &r32);
        }
        assert!(!big.hides_box(0.6, [0, 0, 20, 4]) && big.hides_box(0.6, [0, 0, 15, 4]));
        // Unorm depths: the bounds are whole numbers, rounded up.
        let mut u = DepthBound::new(65535.0, true, &rect);
        r.clear_to(100.25);
        for _ in 0..DepthBound::FIRST {
            u.advance::<f32x8>(1, &r);
        }
        assert!(u.hides(101.0) && !u.hides(100.5));
    }

    #[test]
    fn nearest_fragment_wins_in_either_order() {
        let vp = Viewport::new(16, 16);
        let r = crate::bins::grid::TileGrid::new(16, 16, 16).rect(0);
        let near = tri(&vp, [(0.0, 0.0, 0.3), (16.0, 0.0, 0.3), (0.0, 16.0, 0.3)]);
        let far = tri(&vp, [(0.0, 0.0, 0.6), (16.0, 0.0, 0.6), (0.0, 16.0, 0.6)]);
        for order in [[(0u32, &near), (1, &far)], [(1, &far), (0, &near)]] {
            let mut tr = TileRaster::new(16);
            for (id, t) in order {
                tr.draw(&r, t, id, &NoAlphaTest);
            }
            assert_eq!(tr.vis_at(2, 2), 0);
            assert_eq!(tr.depth_at(2, 2), 0.3);
            assert_eq!(tr.vis_at(15, 15), NO_TRIANGLE);
            assert_eq!(tr.depth_at(15, 15), 1.0);
        }
        // Equal depth: LESS keeps the first.
        let mut tr = TileRaster::new(16);
        tr.draw(&r, &near, 5, &NoAlphaTest);
        tr.draw(&r, &near, 6, &NoAlphaTest);
        assert_eq!(tr.vis_at(1, 1), 5);
    }
}
