//! Stage 5, rasterization: one tile's bins into its tile-local depth and visibility buffers
//! ([`TileRaster`]).
//!
//! A tile worker owns its buffers, so the depth test needs no atomics and no locks. Per
//! triangle the tile walks its bounding box ([`crate::tile::walk`]: 8 × 8 blocks, or columns of
//! 8 for a narrow box); a box of at most 2×2 pixels is tested pixel by pixel. Rows are
//! depth-tested and written without branching on the result, which is as good as random at a
//! column's ends. The visibility buffer keeps the id of the nearest triangle per pixel; its
//! attributes are interpolated once, afterwards, for the winner only (see
//! [`crate::tile::gbuffer`]).
//!
//! Overflow bound: per tile, an edge that is neither trivially inside nor outside of the
//! triangle's box within the tile has `|value| <= (|a| + |b|) · span`, with `|a|, |b| < 2^22`
//! (guard band, `limits.rs`) and `span <= 128 + 2·7` (tile plus block overhang), so every
//! 32-bit edge value stays below `2^31`.

use wide::{f32x8, i32x8};

use crate::bins::grid::TileRect;
use crate::front::setup::{TriSetup, FLAG_ALPHA_TEST};
use crate::simd::LANES;
use crate::simd::{F8, I8};
use crate::tile::walk::clip_box;
use crate::tile::walk::depth_pass;
use crate::tile::walk::each_lane;
use crate::tile::walk::walk;
use crate::tile::walk::walk_column;
use crate::tile::walk::AlphaTest;
use crate::tile::walk::ByClosure;
use crate::tile::walk::ColumnEdges;
use crate::tile::walk::DepthWrite;
use crate::tile::walk::COLUMNS;
use crate::tile::walk::LANE_I;

/// Visibility id of a pixel no triangle covers.
pub const NO_TRIANGLE: u32 = u32::MAX;

/// A tile's depth and visibility buffers, `size × size`, row-major, 8 pixels per SIMD group.
#[derive(Clone, Debug)]
pub struct TileRaster {
    pub(crate) size: usize,
    /// Window depth per pixel (1.0 where nothing was drawn).
    pub depth: Vec<f32x8>,
    /// Visibility id per pixel ([`NO_TRIANGLE`] where nothing was drawn), as i32 bit patterns.
    pub vis: Vec<i32x8>,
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
                // A tree of comparisons over the lanes, not a loop over a slice of them: the
                // loop's bookkeeping would outweigh its comparisons.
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

    /// [`TileRaster::draw`] in the lanes `F` (the dispatcher's choice, see `crate::simd`).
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
            // One column, the commonest case: a call of its own keeps it out of the loop below.
            let edges = ColumnEdges::new(t, clipped);
            walk_column::<F>(r, t, &edges, clipped, self.size, &mut write);
        } else if bx1 - bx0 < COLUMNS * LANES as i32 {
            // At most 32 pixels wide (most triangles of a mid-sized mesh, and the parts of
            // bigger ones a tile clips): columns of 8 pixels, each one unaligned group per row,
            // where the aligned blocks would often take two. 32 ran fewer instructions than
            // limits of 16, 24 or 64 px, or columns at every width.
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
    use crate::front::setup::FLAG_UNORM_DEPTH;
    use crate::front::setup::{setup_triangle, SetupVertex};
    use crate::front::viewport::{DepthFormat, ScreenVertex, Viewport};
    use crate::tile::depth_bound::{DepthBound, Occlusion};
    use crate::tile::walk::NoAlphaTest;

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
