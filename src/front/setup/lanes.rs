//! Set-up in eight lanes: classification, edge equations and attribute planes of eight
//! triangles at a time, bit-identical to the scalar set-up, for the front end's batches and the
//! tile phase's batched set-up of triangles binned by reference.

use crate::front::setup::{Plane, TriSetup, FLAG_FRONT, FLAG_UNORM_DEPTH};
use crate::front::viewport::{ScreenVertex, Viewport};
use crate::simd::{F8, I8};

/// The snapped corners of eight triangles, lane `l` triangle `l`, stored a vertex at a time and
/// transposed into lanes by [`I8::transpose`]: one 16-byte store per corner and a transposition
/// in registers cost less than storing the fields one by one into per-lane arrays loaded as
/// vectors.
#[derive(Clone, Copy, Default)]
pub(crate) struct Corners8 {
    /// `q[k][l]`: corner `k` of lane `l` as `[x, y, z bits, 1/w bits]`.
    pub q: [[[i32; 4]; 8]; 3],
}

impl Corners8 {
    /// Puts `s` as corner `k` of lane `l`.
    #[inline(always)]
    pub fn set(&mut self, k: usize, l: usize, s: &ScreenVertex) {
        self.q[k][l] = [s.x, s.y, s.z.to_bits() as i32, s.inv_w.to_bits() as i32];
    }
}

/// What [`classify8`] decided for eight triangles, lane `l` in bit `l` of each mask. Every lane
/// of the eight is in exactly one mask: the first, in this order, whose test it fails, as the
/// scalar [`classify`] checks them.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Verdicts8 {
    /// A corner lies 2^13 sub-pixel units or more from corner 0 on some axis: not decided
    /// here (the scalar [`classify`] does it).
    pub large: u32,
    /// Rejected as [`Rejected::Degenerate`].
    pub degenerate: u32,
    /// Rejected as [`Rejected::BackFace`] (only where back faces are culled).
    pub backface: u32,
    /// Rejected as [`Rejected::NoSamples`].
    pub no_samples: u32,
    /// Rejected as [`Rejected::NonFinite`].
    pub nonfinite: u32,
    /// Covers no pixel centre ([`covers_a_centre`]).
    pub uncovered: u32,
    /// Passed [`classify`] (and, where asked, [`covers_a_centre`]): bin it with its box.
    pub keep: u32,
}

/// Corner offsets below this many sub-pixel units keep [`classify8`]'s products within `i32`:
/// `Δ·Δ < 2^28` for the area, and the edge values at the box's centres likewise.
pub(crate) const SMALL: i32 = 1 << 13;

/// Corner offsets below this many sub-pixel units keep [`setup8`]'s area, `Δ·Δ − Δ·Δ`, within
/// `i32`: each product is below 2^30. Nothing else it computes in lanes grows with the
/// triangle (the corners and the target's centre lie within `±2^21`).
pub(crate) const SETUP_SMALL: i32 = 1 << 15;

/// Eight triangles' snapped corners in lanes (lane `l` triangle `l`, corners in submitted
/// order), with what [`classify8`] and [`setup8`] both derive first: the size bound, the
/// signed area and orientation, and the pixel box of [`classify_binned`].
pub(crate) struct Lanes8<F: F8> {
    x: [F::I; 3],
    y: [F::I; 3],
    /// Depth and `1/w` of each corner, as bits.
    zw: [[F::I; 2]; 3],
    /// Lanes whose corners lie within `small` of corner 0 on each axis (the others wrap).
    small: F::I,
    /// Twice the signed area (negative where front-facing).
    area: F::I,
    /// Front-facing lanes.
    front: F::I,
    /// `[x0, y0, x1, y1]`, inclusive, possibly empty.
    bbox: [F::I; 4],
}

impl<F: F8> Lanes8<F> {
    #[inline(always)]
    fn new(c: &Corners8, vp: &Viewport, small: i32) -> Lanes8<F> {
        let i = F::I::splat;
        let zero = i(0);
        let [q0, q1, q2] = [
            F::I::transpose(&c.q[0]),
            F::I::transpose(&c.q[1]),
            F::I::transpose(&c.q[2]),
        ];
        let x = [q0[0], q1[0], q2[0]];
        let y = [q0[1], q1[1], q2[1]];
        let (d1x, d1y) = (x[1] - x[0], y[1] - y[0]);
        let (d2x, d2y) = (x[2] - x[0], y[2] - y[0]);
        // Functions, not closures: a closure here stays a call in one of the callers, without
        // its target features.
        #[inline(always)]
        fn within<I: I8>(d: I, small: i32) -> I {
            d.cmp_gt(I::splat(-small)) & d.cmp_lt(I::splat(small))
        }
        #[inline(always)]
        fn ceil_shr<I: I8>(a: I, bits: u32) -> I {
            I::splat(0) - (I::splat(0) - a).shr(bits)
        }
        let area = d1x * d2y - d2x * d1y;
        // The pixel box, as in `classify_binned`.
        let (m, half) = (i(vp.sample_margin), i(vp.one / 2));
        let xmin = x[0].min(x[1]).min(x[2]) - m;
        let xmax = x[0].max(x[1]).max(x[2]) + m;
        let ymin = y[0].min(y[1]).min(y[2]) - m;
        let ymax = y[0].max(y[1]).max(y[2]) + m;
        Lanes8 {
            x,
            y,
            zw: [[q0[2], q0[3]], [q1[2], q1[3]], [q2[2], q2[3]]],
            small: within(d1x, small)
                & within(d1y, small)
                & within(d2x, small)
                & within(d2y, small),
            area,
            front: area.cmp_lt(zero),
            bbox: [
                (i(vp.cx) + ceil_shr(xmin - half, vp.bits)).max(zero),
                (i(vp.cy) + ceil_shr(ymin - half, vp.bits)).max(zero),
                (i(vp.cx) + (xmax - half).shr(vp.bits)).min(i(vp.width as i32 - 1)),
                (i(vp.cy) + (ymax - half).shr(vp.bits)).min(i(vp.height as i32 - 1)),
            ],
        }
    }
}

/// The fill rule's bias of edges with deltas `(dx, dy)` in lanes, as [`edge`] gives it: 0 on a
/// top or left edge, −1 (all bits) elsewhere.
#[inline(always)]
pub(crate) fn fill_bias<I: I8>(dx: I, dy: I) -> I {
    let zero = I::splat(0);
    !((dy.cmp_eq(zero) & dx.cmp_gt(zero)) | dy.cmp_lt(zero))
}

/// Three lanes' bits as floats. Not `.map(I8::to_bits)`: the array's `map` stays a call in
/// one caller, without its target features (CI's check of the binary catches that).
#[inline(always)]
pub(crate) fn bits3<I: I8>(v: [I; 3]) -> [I::F; 3] {
    [v[0].to_bits(), v[1].to_bits(), v[2].to_bits()]
}

/// Corner values re-ordered as [`classify_binned`] does: corners 1 and 2 swapped in the
/// `front` lanes, so that the area is positive.
#[inline(always)]
pub(crate) fn oriented<I: I8>(front: I, v: [I; 3]) -> [I; 3] {
    [v[0], front.blend(v[2], v[1]), front.blend(v[1], v[2])]
}

/// [`classify`] (and [`covers_a_centre`] where `drop_uncovered`) of eight triangles at once, in
/// `i32` lanes: the same verdicts, checked in the same order, and the same pixel boxes, for
/// every triangle whose corners lie within [`SMALL`] of its corner 0; larger ones are
/// answered `large` ([`Verdicts8`]). Exact because those bounds keep every product and sum
/// below 2^31: the area's `Δ·Δ`, and the edge values `Δ·(s − v)` at the box's centres, whose
/// distance from a corner is below the triangle's extent (a non-empty box lies within the
/// corners' box, with no multisampling margin where centres are tested). Lanes outside the
/// bounds wrap, harmlessly.
#[inline(always)]
pub(crate) fn classify8<F: F8>(
    c: &Corners8,
    vp: &Viewport,
    cull_back: bool,
    drop_uncovered: bool,
) -> (Verdicts8, [[i32; 8]; 4]) {
    let i = F::I::splat;
    let zero = i(0);
    let Lanes8 {
        x,
        y,
        zw,
        small,
        area,
        front,
        bbox: [x0, y0, x1, y1],
    } = Lanes8::<F>::new(c, vp, SMALL);
    let half = i(vp.one / 2);
    let degenerate = area.cmp_eq(zero);
    let empty = x0.cmp_gt(x1) | y0.cmp_gt(y1);
    let mut finite = i(-1);
    for [z, w] in zw {
        let (z, w) = (z.to_bits(), w.to_bits());
        finite = finite & (z.is_finite() & w.is_finite() & w.cmp_gt(F::splat(0.0))).to_bits();
    }
    let mut uncovered = zero;
    if drop_uncovered {
        // `covers_a_centre` on the corners re-ordered to positive area.
        let (wide, high) = (x1.cmp_gt(x0), y1.cmp_gt(y0));
        let tiny = (x1 - x0).cmp_lt(i(2)) & (y1 - y0).cmp_lt(i(2));
        let one = i(vp.one);
        let sx = (x0 - i(vp.cx)) * one + half;
        let sy = (y0 - i(vp.cy)) * one + half;
        let (vx, vy) = (oriented(front, x), oriented(front, y));
        let mut inside = [i(-1); 4];
        for k in 0..3 {
            let (ax, ay, bx, by) = (vx[k], vy[k], vx[(k + 1) % 3], vy[(k + 1) % 3]);
            let (dx, dy) = (bx - ax, by - ay);
            let e = dx * (sy - ay) - dy * (sx - ax) + fill_bias(dx, dy);
            let ex = (zero - dy * one) & wide;
            let ey = (dx * one) & high;
            let ok = |v: F::I| v.cmp_gt(i(-1));
            inside[0] = inside[0] & ok(e);
            inside[1] = inside[1] & ok(e + ex);
            inside[2] = inside[2] & ok(e + ey);
            inside[3] = inside[3] & ok(e + ex + ey);
        }
        uncovered = tiny & !(inside[0] | inside[1] | inside[2] | inside[3]);
    }
    let masks = [
        small.move_mask(),
        degenerate.move_mask(),
        front.move_mask(),
        empty.move_mask(),
        finite.move_mask(),
        uncovered.move_mask(),
    ];
    let [small, degenerate, front, empty, finite, uncovered] = masks;
    // Each test takes its lanes out of those still undecided, as the scalar checks return.
    let mut left = small & 0xff;
    let mut take = |m: u32| {
        let t = left & m;
        left &= !m;
        t
    };
    let verdicts = Verdicts8 {
        large: !small & 0xff,
        degenerate: take(degenerate),
        backface: take(if cull_back { !front } else { 0 }),
        no_samples: take(empty),
        nonfinite: take(!finite),
        uncovered: take(uncovered),
        keep: left,
    };
    (
        verdicts,
        [x0.to_array(), y0.to_array(), x1.to_array(), y1.to_array()],
    )
}

/// [`classify_binned`] and [`raster_setup`] of eight triangles at once, for the bin entries
/// that are set up again in their tiles: per lane the same [`TriSetup`], to the bit, for every
/// triangle within [`SETUP_SMALL`] of its corner 0 ([`Setup8::lane`]; larger ones are left to the
/// scalar set-up). The lanes hold what the set-up computes in `i32` and `f32`; only the edge
/// constants, which need 64 bits, and the depth range are finished per lane.
///
/// Exact: the integer steps and offsets are those of the scalar code, within `i32` because
/// snapped corners and the target's centre lie within `±2^21` sub-pixel units; the planes are
/// the same `f32` operations in the same order (no fused multiply-add), and `SETUP_SMALL` keeps the
/// area below `2^27`, so converting it from `i32` rounds as converting it from `i64` does.
pub(crate) struct Setup8 {
    /// Lanes decided here: those with corners, within [`SETUP_SMALL`].
    handled: u32,
    /// The handled lanes that the occlusion test left: those [`Setup8::lane`] holds.
    live: u32,
    /// The live lanes' set-up; `None` where no lane is live (it is not computed then).
    pub(crate) lanes: Option<SetupLanes>,
}

/// [`Setup8`]'s per-lane values.
pub(crate) struct SetupLanes {
    /// Front-facing lanes.
    front: u32,
    /// The flags every lane has: the depth format's and the sub-pixel bits.
    flags: u32,
    a: [[i32; 8]; 3],
    b: [[i32; 8]; 3],
    /// Pixel `(0, 0)`'s sample relative to each edge's first corner, in sub-pixel units.
    ox: [[i32; 8]; 3],
    oy: [[i32; 8]; 3],
    /// The fill rule's bias per edge (0 or −1).
    bias: [[i32; 8]; 3],
    bbox: [[i32; 8]; 4],
    /// The corners' depths, re-ordered as the set-up orders the corners.
    z: [[f32; 8]; 3],
    zdx: [f32; 8],
    zdy: [f32; 8],
    x_ref: [f32; 8],
    y_ref: [f32; 8],
}

/// See [`Setup8`]; `lanes` has a bit for each lane whose corners `c` holds (the others are
/// garbage, and [`Setup8::handled`] says no for them). `hidden(l, zmin, bbox)` is asked for
/// each handled lane whose nearest corner's depth `zmin` is not below `near`, with its pixel
/// box, before the rest is set up: a tile's occlusion test, which hides half of a big closed
/// mesh's entries, so that a batch it hides whole costs only its corners and boxes.
#[inline(always)]
pub(crate) fn setup8<F: F8>(
    c: &Corners8,
    lanes: u32,
    vp: &Viewport,
    near: f32,
    mut hidden: impl FnMut(usize, f32, [i32; 4]) -> bool,
) -> Setup8 {
    let i = F::I::splat;
    let zero = i(0);
    let l = Lanes8::<F>::new(c, vp, SETUP_SMALL);
    let z = bits3(oriented(l.front, [l.zw[0][0], l.zw[1][0], l.zw[2][0]]));
    let handled = l.small.move_mask() & lanes;
    let mut live = handled;
    let zmin = z[0].min(z[1]).min(z[2]);
    let mut todo = handled & !zmin.cmp_lt(F::splat(near)).to_bits().move_mask();
    if todo != 0 {
        let (zmin, bb) = (zmin.to_array(), l.bbox.map(I8::to_array));
        while todo != 0 {
            let k = todo.trailing_zeros() as usize;
            todo &= todo - 1;
            if hidden(k, zmin[k], [bb[0][k], bb[1][k], bb[2][k], bb[3][k]]) {
                live &= !(1 << k);
            }
        }
    }
    if live == 0 {
        return Setup8 {
            handled,
            live,
            lanes: None,
        };
    }
    let (x, y) = (oriented(l.front, l.x), oriented(l.front, l.y));
    let (one, half) = (vp.one, vp.one / 2);
    let (ox, oy) = (i(half - vp.cx * one), i(half - vp.cy * one));
    let mut edges = [[[0i32; 8]; 3]; 5];
    for k in 0..3 {
        let (ax, ay) = (x[k], y[k]);
        let (dx, dy) = (x[(k + 1) % 3] - ax, y[(k + 1) % 3] - ay);
        edges[0][k] = (zero - dy).to_array();
        edges[1][k] = dx.to_array();
        edges[2][k] = (ox - ax).to_array();
        edges[3][k] = (oy - ay).to_array();
        edges[4][k] = fill_bias(dx, dy).to_array();
    }
    let [a, b, ox, oy, bias] = edges;
    // `Planes` in lanes.
    let inv_one = F::splat(1.0 / one as f32);
    let f = F::from_i32;
    let (e1x, e1y) = (f(x[1] - x[0]) * inv_one, f(y[1] - y[0]) * inv_one);
    let (e2x, e2y) = (f(x[2] - x[0]) * inv_one, f(y[2] - y[0]) * inv_one);
    let area = l.front.blend(zero - l.area, l.area);
    let inv_area = F::splat(one as f32 * one as f32) / f(area);
    let (d1, d2) = (z[1] - z[0], z[2] - z[0]);
    Setup8 {
        handled,
        live,
        lanes: Some(SetupLanes {
            front: l.front.move_mask(),
            flags: if vp.depth.unorm_scale().is_some() {
                FLAG_UNORM_DEPTH
            } else {
                0
            } | (vp.bits << 24),
            a,
            b,
            ox,
            oy,
            bias,
            bbox: l.bbox.map(I8::to_array),
            z: z.map(F8::to_array),
            zdx: ((d1 * e2y - d2 * e1y) * inv_area).to_array(),
            zdy: ((d2 * e1x - d1 * e2x) * inv_area).to_array(),
            x_ref: (F::splat(vp.cx as f32) + f(x[0]) * inv_one - F::splat(0.5)).to_array(),
            y_ref: (F::splat(vp.cy as f32) + f(y[0]) * inv_one - F::splat(0.5)).to_array(),
        }),
    }
}

impl Setup8 {
    /// Whether lane `l` was decided here: set up ([`Setup8::lane`]) or hidden.
    #[inline(always)]
    pub fn handled(&self, l: usize) -> bool {
        self.handled >> l & 1 != 0
    }

    /// Lane `l`'s set-up, as `raster_setup(&classify_binned(..), vp, 0)` gives it; `None` for a
    /// lane not [handled](Setup8::handled) here or hidden.
    #[inline(always)]
    pub fn lane(&self, l: usize) -> Option<TriSetup> {
        if self.live >> l & 1 == 0 {
            return None;
        }
        let s = self.lanes.as_ref()?;
        let k0 = |k: usize| {
            s.b[k][l] as i64 * s.oy[k][l] as i64
                + s.a[k][l] as i64 * s.ox[k][l] as i64
                + s.bias[k][l] as i64
        };
        let z = [s.z[0][l], s.z[1][l], s.z[2][l]];
        let bb = &s.bbox;
        Some(TriSetup {
            a: [s.a[0][l], s.a[1][l], s.a[2][l]],
            b: [s.b[0][l], s.b[1][l], s.b[2][l]],
            k0: [k0(0), k0(1), k0(2)],
            bbox: [bb[0][l], bb[1][l], bb[2][l], bb[3][l]],
            z: Plane {
                c: z[0],
                dx: s.zdx[l],
                dy: s.zdy[l],
            },
            zmin: z[0].min(z[1]).min(z[2]),
            zmax: z[0].max(z[1]).max(z[2]),
            x_ref: s.x_ref[l],
            y_ref: s.y_ref[l],
            flags: s.flags | if s.front >> l & 1 != 0 { FLAG_FRONT } else { 0 },
        })
    }
}

/// [`attr_from_corners`] of eight triangles at once, in lanes, for the fused pass's set-up of
/// the triangles a tile shows (`gbuffer::NormalTri`): per lane the same planes and reference
/// point, to the bit, for every triangle within [`SETUP_SMALL`] of its corner 0 with a non-zero
/// area; the others are left to the scalar code. Exact for the reasons [`setup8`]'s planes are:
/// the same `f32` operations in the same order, and an area that converts from `i32` as it
/// does from `i64`. The source corners' one-hot weights are multiplied as the scalar code
/// multiplies them (`0 · 1/w` included), so even their zeros' signs agree.
pub(crate) struct AttrPlanes8<F: F8> {
    /// Lanes set up here.
    pub live: u32,
    /// `1/w`: constant, x step, y step.
    pub w: [F; 3],
    /// `β1 / w`.
    pub b1: [F; 3],
    /// `β2 / w`.
    pub b2: [F; 3],
    /// Reference point (corner 0, relative to pixel centres), before any sample shift.
    pub x_ref: F,
    /// See [`AttrPlanes8::x_ref`].
    pub y_ref: F,
}

/// See [`AttrPlanes8`]; `lanes` has a bit for each lane whose corners `c` holds.
#[inline(always)]
pub(crate) fn attr_planes8<F: F8>(c: &Corners8, lanes: u32, vp: &Viewport) -> AttrPlanes8<F> {
    let i = F::I::splat;
    let zero = i(0);
    let l = Lanes8::<F>::new(c, vp, SETUP_SMALL);
    let live = (l.small & !l.area.cmp_eq(zero)).move_mask() & lanes;
    let (x, y) = (oriented(l.front, l.x), oriented(l.front, l.y));
    let w = bits3(oriented(l.front, [l.zw[0][1], l.zw[1][1], l.zw[2][1]]));
    let one = vp.one;
    let inv_one = F::splat(1.0 / one as f32);
    let f = F::from_i32;
    let (e1x, e1y) = (f(x[1] - x[0]) * inv_one, f(y[1] - y[0]) * inv_one);
    let (e2x, e2y) = (f(x[2] - x[0]) * inv_one, f(y[2] - y[0]) * inv_one);
    let area = l.front.blend(zero - l.area, l.area);
    let inv_area = F::splat(one as f32 * one as f32) / f(area);
    // A function, not a closure: the closure stays a call, without the caller's target
    // features.
    #[inline(always)]
    fn plane<F: F8>(f: [F; 3], e: [F; 5]) -> [F; 3] {
        let [e1x, e1y, e2x, e2y, inv_area] = e;
        let (d1, d2) = (f[1] - f[0], f[2] - f[0]);
        [
            f[0],
            (d1 * e2y - d2 * e1y) * inv_area,
            (d2 * e1x - d1 * e2x) * inv_area,
        ]
    }
    let e = [e1x, e1y, e2x, e2y, inv_area];
    // The weights of corners 1 and 2 after `oriented`: swapped in the front lanes.
    let (fz, f1) = (F::splat(0.0), F::splat(1.0));
    let front = l.front.to_bits();
    let (y1, y2) = (front.blend(fz, f1), front.blend(f1, fz));
    AttrPlanes8 {
        live,
        w: plane(w, e),
        b1: plane([fz * w[0], y1 * w[1], y2 * w[2]], e),
        b2: plane([fz * w[0], y2 * w[1], y1 * w[2]], e),
        x_ref: F::splat(vp.cx as f32) + f(l.x[0]) * inv_one - F::splat(0.5),
        y_ref: F::splat(vp.cy as f32) + f(l.y[0]) * inv_one - F::splat(0.5),
    }
}
