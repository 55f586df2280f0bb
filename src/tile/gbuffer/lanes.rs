//! Eight-lane helpers of the g-buffer fill: a plane evaluated along a row,
//! `v(x, y) = c + dx · x + dy · y`, masked stores into the channel planes.

use crate::front::setup::Plane;
use crate::simd::{F8, I8};

/// Plane `p` on the row `fy` from the set-up's reference: `(c, dx, dy · fy)`, splatted.
#[inline(always)]
pub(crate) fn row_plane<F: F8>(p: &Plane, fy: f32) -> (F, F, F) {
    (F::splat(p.c), F::splat(p.dx), F::splat(p.dy * fy))
}

/// The pixel columns `px0 .. px0 + 8` as floats.
#[inline(always)]
pub(crate) fn columns8<F: F8>(px0: i32) -> F {
    F::from_i32(F::I::splat(px0) + F::I::new([0, 1, 2, 3, 4, 5, 6, 7]))
}

/// A plane `(c, dx, dy · fy)` of one row at offsets `fx`: [`Plane::eval`]'s operations in its
/// order.
#[inline(always)]
pub(crate) fn eval<F: F8>((c, dx, dy): (F, F, F), fx: F) -> F {
    (c + dx * fx) + dy
}

/// glam's `Vec3::normalize_or_zero` in 8 lanes, with its operations in its order, so each lane
/// equals the scalar result: `v / |v|`, or zero where `1 / |v|` is not finite and positive.
#[inline(always)]
pub(crate) fn normalize_or_zero8<F: F8>(v: [F; 3]) -> [F; 3] {
    let rcp = F::splat(1.0) / ((v[0] * v[0] + v[1] * v[1]) + v[2] * v[2]).sqrt();
    // Finite and positive: two ordered compares, false for NaN (`is_finite` tested the
    // exponent bits apart).
    let ok = rcp.cmp_gt(F::splat(0.0)) & rcp.cmp_lt(F::splat(f32::INFINITY));
    let zero = F::splat(0.0);
    [
        ok.blend(v[0] * rcp, zero),
        ok.blend(v[1] * rcp, zero),
        ok.blend(v[2] * rcp, zero),
    ]
}

/// The lanes of `bits` (bit `l` = lane `l`) as a float lane mask.
#[inline(always)]
pub(crate) fn lane_mask<F: F8>(bits: u32) -> F {
    let b = F::I::new([1, 2, 4, 8, 16, 32, 64, 128]);
    (F::I::splat(bits as i32) & b).cmp_eq(b).to_bits()
}

/// Stores `v` into `plane[i..i + 8]` in the lanes of `bits` (`mask` the same as a lane mask),
/// keeping the others.
#[inline(always)]
pub(crate) fn put8<F: F8>(plane: &mut [f32], i: usize, v: F, mask: F, bits: u32) {
    let Some(dst) = plane
        .get_mut(i..i + 8)
        .and_then(|d| <&mut [f32; 8]>::try_from(d).ok())
    else {
        return;
    };
    if bits == 0xff {
        *dst = v.to_array();
    } else {
        mask.blend_into(v, dst);
    }
}

/// [`put8`] into three planes, their spans checked before any store: one at a time, each
/// store made the compiler reload the next plane's pointer and length, and test `bits` again.
#[inline(always)]
pub(crate) fn put8x3<F: F8>(planes: &mut [Vec<f32>; 3], i: usize, v: [F; 3], mask: F, bits: u32) {
    let [p0, p1, p2] = planes;
    let (Some(d0), Some(d1), Some(d2)) = (span8(p0, i), span8(p1, i), span8(p2, i)) else {
        return;
    };
    if bits == 0xff {
        *d0 = v[0].to_array();
        *d1 = v[1].to_array();
        *d2 = v[2].to_array();
    } else {
        mask.blend_into(v[0], d0);
        mask.blend_into(v[1], d1);
        mask.blend_into(v[2], d2);
    }
}

/// `plane[i..i + 8]` as an array, if it has them.
#[inline(always)]
pub(crate) fn span8(plane: &mut [f32], i: usize) -> Option<&mut [f32; 8]> {
    plane.get_mut(i..i + 8)?.try_into().ok()
}
