//! The walk over one triangle's box in a tile, and the depth-tested writes it drives.
//!
//! The box is walked in 8 × 8 blocks: a block whose corners put it outside an edge is skipped,
//! a block inside all three edges needs no edge test, the others test a row of 8 pixels at a
//! time. For an edge `E(x, y) = a·x + b·y + c`, a block's corner values step by `8a` and `8b`,
//! and its rows' lane values are `E(x0, y) + a·[0, 1, …, 7]`. A box less than [`COLUMNS`]
//! blocks wide is walked in columns of 8 pixels instead, each column only over the rows where
//! every edge has a lane of the column inside it. Each covered row goes to a [`Rows`]: the depth
//! test and write ([`DepthWrite`]) or a closure.

use crate::bins::grid::TileRect;
use crate::front::setup::{TriSetup, FLAG_ALPHA_TEST, FLAG_UNORM_DEPTH};
use crate::simd::LANES;
use crate::simd::{F8, I8};
use wide::{f32x8, i32x8};

/// Boxes narrower than this many 8-pixel columns are walked column by column.
pub(crate) const COLUMNS: i32 = 4;
pub(crate) const LANE_I: [i32; 8] = [0, 1, 2, 3, 4, 5, 6, 7];

/// How far a column's first and last rows are widened past their f32 estimates
/// ([`walk_column`]): the quotients that bound a column are at most its height (below `2^8`),
/// with a relative error below `2^-21`, so an estimate is within `2^-13` of the exact one and
/// the widened bounds never cut a row with coverage (at worst they keep one without).
pub(crate) const ROW_EPS: f32 = 1.0 / 1024.0;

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
    pub(crate) depth: &'a mut [f32x8],
    pub(crate) vis: &'a mut [i32x8],
    pub(crate) id_v: F::I,
    pub(crate) t: &'a TriSetup,
    pub(crate) id: u32,
    pub(crate) alpha: &'a dyn AlphaTest,
}

impl<F: F8> DepthWrite<'_, F> {
    /// Tests and writes the 8 pixels from tile-local pixel index `at` on (a group's start,
    /// `slot · 8`, or, for a column, anywhere in a row with 8 pixels left); the lanes that
    /// passed, if any.
    #[inline(always)]
    pub(crate) fn write_at(
        &mut self,
        at: usize,
        px0: i32,
        py: i32,
        cov: F::I,
        z: F,
    ) -> Option<F::I> {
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
/// where one would mispredict): where no lane passes they write back what was there.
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
    /// bound (`tile::raster`'s module comment) the values of a tested edge fit 32 bits within
    /// the box, and an untested one's lanes stay 0, so they are covered.
    test: [i32; 3],
    /// Per lane `lane · a` of the tested edges.
    lane_a: [F::I; 3],
    /// The tested edges' steps from row to row.
    step: [F::I; 3],
}

impl<F: F8> ColumnEdges<F> {
    #[inline(always)]
    pub(crate) fn new(t: &TriSetup, bbox: [i32; 4]) -> ColumnEdges<F> {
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
    // and bottom rows of a column's box are often empty.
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
    // Columns of at most 3 rows walk them all: the bound costs more than it skips there.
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
        // bound in `tile::raster`'s module comment).
        let e0 = (ek[k] + t.a[k] as i64 * (px0 - bx0) as i64 + t.b[k] as i64 * dy_lo as i64) as i32;
        ev[k] = F::I::splat(e0 & e.test[k]) + e.lane_a[k];
    }
    let step = e.step;
    let px = F::I::splat(px0) + lane_i;
    // The sign bit in the lanes outside the box, so that one OR with the edges marks them
    // uncovered (an AND with a box mask compiles to a pack and an unpack per row).
    let out_box = !(px.cmp_gt(F::I::splat(bx0 - 1)) & px.cmp_lt(F::I::splat(bx1 + 1)))
        & F::I::splat(i32::MIN);
    let fx = F::from_i32(px) - F::splat(t.x_ref);
    let zrow = F::splat(t.z.c) + F::splat(t.z.dx) * fx;
    let unorm = t.flags & FLAG_UNORM_DEPTH != 0;
    let py0 = by0 + dy_lo;
    // Cut-outs: a loop of their own, through the lane-by-lane alpha test (merged with the
    // loop below, it would slow every column, cut-out or not).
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
        // Exclusive: an inclusive range's exhaustion flag costs instructions every row.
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
        // The row as a float, stepped: exact (rows are far below 2^24), and one addition a
        // row where the conversion takes two instructions.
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
