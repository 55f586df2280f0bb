//! Stage 1, the vertex phase: world-space positions to clip space, window coordinates and clip
//! outcodes, in batches (which the renderer spreads over its threads).
//!
//! Output ([`Vertices`]) is split by who reads it: the clip-space position (read only for the
//! few triangles that need clipping), the snapped window vertex (read by every triangle set-up:
//! one 16-byte load per corner), and the outcode (one byte, read first to classify).

use glam::{DVec4, Mat4, Vec3, Vec4};

use crate::front::viewport::{
    ScreenVertex, Viewport, OUT_BOTTOM, OUT_FAR, OUT_LEFT, OUT_NEAR, OUT_NONFINITE, OUT_RIGHT,
    OUT_TOP,
};
use crate::limits::GUARD_BAND_PX;
#[cfg(test)]
use crate::limits::SUBPIXEL_ONE;
use crate::simd::{F8, I8};

/// The vertex phase's output, reused across frames.
#[derive(Default, Debug)]
pub struct Vertices {
    /// Snapped window-space vertices (meaningful where the outcode is 0).
    pub screen: Vec<ScreenVertex>,
    /// Outcodes (`OUT_*` bits).
    pub outcode: Vec<u8>,
}

/// Vertices per batch (at least): large enough to amortise a thread's taking it, small enough
/// to balance.
pub(crate) const BATCH: usize = 4096;

/// `clip = eye_rel_clip * (p - eye)` in f64, for positions whose f32 transform overflows.
#[inline]
pub fn transform64(p: Vec3, eye: Vec3, eye_rel_clip: &Mat4) -> DVec4 {
    eye_rel_clip.as_dmat4() * (p.as_dvec3() - eye.as_dvec3()).extend(1.0)
}

/// `out` sized for `positions`, and both cut into batches of `batch` consecutive vertices
/// (the last may be shorter), for [`transform_batch_at`].
pub(crate) fn batches<'a>(
    positions: &'a [Vec3],
    out: &'a mut Vertices,
    batch: usize,
) -> impl Iterator<Item = Batch<'a>> {
    let n = positions.len();
    out.screen.resize(n, ScreenVertex::default());
    out.outcode.resize(n, 0);
    let batch = batch.max(1);
    positions
        .chunks(batch)
        .zip(out.screen.chunks_mut(batch))
        .zip(out.outcode.chunks_mut(batch))
        .map(|((p, s), o)| Batch { p, s, o })
}

/// One batch of [`transform`]: positions in, snapped vertices and outcodes out (equal lengths).
pub(crate) struct Batch<'a> {
    p: &'a [Vec3],
    s: &'a mut [ScreenVertex],
    o: &'a mut [u8],
}

crate::simd::dispatch! {
    /// Transforms one batch (see [`transform_batch_v`]) in the build of `level` (one
    /// [`crate::simd::Simd::level`] returned).
    pub(crate) fn transform_batch_at(level: Level, b: Batch<'_>, eye: Vec3, m: &Mat4, vp: &Viewport)
        = transform_batch_v;
}

/// One vertex of [`transform_batch`], scalar: the reference the 8-wide path equals, and the
/// path of a batch's last few vertices and of vertices near a clip plane.
#[inline(always)]
pub(crate) fn transform_one(
    p: Vec3,
    eye: Vec3,
    eye_rel_clip: &Mat4,
    vp: &Viewport,
) -> (ScreenVertex, u8) {
    let clip = clip_of(p, eye, eye_rel_clip);
    let mut code = vp.outcode(clip);
    if code == OUT_NONFINITE && p.is_finite() {
        code = vp.outcode64(transform64(p, eye, eye_rel_clip));
    }
    let s = if code == 0 {
        vp.project(clip)
    } else {
        ScreenVertex::default()
    };
    (s, code)
}

/// The clip coordinates of position `p` exactly as [`transform`] computes them (which keeps
/// only the snapped vertex and the outcode): for the clipper, which needs them for the few
/// triangles that cross a plane. Storing them for every vertex would cost a 16-byte write per
/// vertex per frame.
#[inline]
pub fn clip_of(p: Vec3, eye: Vec3, eye_rel_clip: &Mat4) -> Vec4 {
    *eye_rel_clip * (p - eye).extend(1.0)
}

/// [`transform_batch`] 8 vertices at a time, in structure-of-arrays lanes: glam's matrix
/// product, [`Viewport::outcode`] and [`Viewport::project`] with their operations in their
/// order (no fused multiply-add), so every lane equals [`transform_one`] to the bit. A lane
/// that is not finite or lies within rounding distance of a side plane, where the scalar
/// outcode falls back to f64, takes the scalar path.
#[inline(always)]
pub(crate) fn transform_batch_v<F: F8>(b: Batch<'_>, eye: Vec3, m: &Mat4, vp: &Viewport) {
    let n = b.p.len().min(b.s.len()).min(b.o.len());
    let full = n / 8 * 8;
    let splat = F::splat;
    let col = |v: Vec4| [splat(v.x), splat(v.y), splat(v.z), splat(v.w)];
    let (c0, c1, c2, c3) = (col(m.x_axis), col(m.y_axis), col(m.z_axis), col(m.w_axis));
    let one = splat(1.0);
    let zero = splat(0.0);
    let abs = |v: F| (v.to_bits() & F::I::splat(i32::MAX)).to_bits();
    let lim = (GUARD_BAND_PX * vp.one) as f32;
    let margin_k = 1.0 / (1u32 << 22) as f32;
    let bit = |mask: F, code: u8| mask.to_bits() & F::I::splat(code as i32);
    for i in (0..full).step_by(8) {
        let p = &b.p[i..i + 8];
        let px = F::new(std::array::from_fn(|l| p[l].x)) - splat(eye.x);
        let py = F::new(std::array::from_fn(|l| p[l].y)) - splat(eye.y);
        let pz = F::new(std::array::from_fn(|l| p[l].z)) - splat(eye.z);
        // Written out, not `array::from_fn`: that stays an out-of-line call, compiled without
        // AVX2, in a kernel with two AVX2 entry points.
        let row = |k: usize| ((c0[k] * px + c1[k] * py) + c2[k] * pz) + c3[k] * one;
        let cl: [F; 4] = [row(0), row(1), row(2), row(3)];
        let [cx, cy, cz, cw] = cl;
        let finite = cx.is_finite() & cy.is_finite() & cz.is_finite() & cw.is_finite();
        let mut slow = !finite.to_bits();
        let mut code = bit((cz + cw).cmp_lt(zero), OUT_NEAR) | bit((cw - cz).cmp_lt(zero), OUT_FAR);
        for (v, g, lo, hi) in [
            (cx, vp.gx, OUT_LEFT, OUT_RIGHT),
            (cy, vp.gy, OUT_BOTTOM, OUT_TOP),
        ] {
            let gw = splat(g) * cw;
            let margin = abs(gw) * splat(margin_k) + splat(f32::MIN_POSITIVE);
            let (dl, dh) = (v + gw, gw - v);
            let near_plane = !abs(dl).cmp_gt(margin).to_bits()
                | !abs(dh).cmp_gt(margin).to_bits()
                | !gw.is_finite().to_bits();
            slow = slow | near_plane;
            code = code | bit(dl.cmp_lt(zero), lo) | bit(dh.cmp_lt(zero), hi);
        }
        let inv_w = one / cw;
        let sx = (cx * inv_w * splat(vp.sx) + splat(vp.ox))
            .max(splat(-lim))
            .min(splat(lim));
        let sy = (cy * inv_w * splat(vp.sy) + splat(vp.oy))
            .max(splat(-lim))
            .min(splat(lim));
        const M: f32 = 12582912.0; // 1.5 * 2^23, as in `round_even`
        let x = ((sx + splat(M)) - splat(M)).trunc_int().to_array();
        let y = ((sy + splat(M)) - splat(M)).trunc_int().to_array();
        let z = ((splat(vp.zs) * (cz * inv_w) + splat(vp.zr) * inv_w) + splat(vp.zo)).to_array();
        let (iw, code, slow) = (inv_w.to_array(), code.to_array(), slow.move_mask());
        for l in 0..8 {
            let (s, o) = if slow >> l & 1 != 0 {
                transform_one(p[l], eye, m, vp)
            } else {
                let code = code[l] as u8;
                let s = if code == 0 {
                    ScreenVertex {
                        x: x[l],
                        y: y[l],
                        z: z[l],
                        inv_w: iw[l],
                    }
                } else {
                    ScreenVertex::default()
                };
                (s, code)
            };
            b.s[i + l] = s;
            b.o[i + l] = o;
        }
    }
    for i in full..n {
        (b.s[i], b.o[i]) = transform_one(b.p[i], eye, m, vp);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::front::viewport::{round_even, round_even64};
    use crate::simd::Level;
    use crate::DepthFormat;

    #[test]
    fn pixel_centres_map_to_ndc_as_gl_does() {
        let vp = Viewport::new(4, 2);
        // NDC (-1, 1) is the top-left corner of the target: 2 pixels left of and 1 above the
        // origin pixel (2, 1).
        let s = vp.project(Vec4::new(-1.0, 1.0, 0.0, 1.0));
        assert_eq!((s.x, s.y), (-2 * SUBPIXEL_ONE, -SUBPIXEL_ONE));
        // The centre of pixel (0, 0) is at NDC (-0.75, 0.5).
        let s = vp.project(Vec4::new(-0.75, 0.5, 0.0, 1.0));
        assert_eq!((s.x, s.y), (vp.center_x(0), vp.center_y(0)));
        assert_eq!(s.z, 0.5);
    }

    #[test]
    fn odd_sizes_keep_pixel_centres_on_the_grid() {
        let vp = Viewport::new(5, 3);
        let s = vp.project(Vec4::new(0.0, 0.0, -1.0, 1.0));
        // NDC 0 is the centre of the middle pixel of an odd-sized target.
        assert_eq!((s.x, s.y), (vp.center_x(2), vp.center_y(1)));
        assert_eq!(s.z, 0.0);
    }

    #[test]
    fn rounding_is_ties_to_even_and_fast_outcodes_are_exact() {
        for x in [
            0.5f32,
            1.5,
            2.5,
            -0.5,
            -1.5,
            2097152.5,
            -2097151.5,
            3.4999998,
            7.0,
            -0.49999997,
        ] {
            assert_eq!(round_even(x), x.round_ties_even(), "{x}");
            assert_eq!(round_even64(x as f64), (x as f64).round_ties_even(), "{x}");
        }
        let vp = Viewport::new(97, 31);
        let mut s = crate::scene::demo::Lcg::new(7u64);
        let mut rnd = || s.next_f64();
        for _ in 0..200_000 {
            let w = (rnd() * 4.0 - 1.0) as f32;
            let mut c = Vec4::new(
                (rnd() - 0.5) as f32 * 40.0,
                (rnd() - 0.5) as f32 * 40.0,
                (rnd() * 2.0 - 1.0) as f32 * w * 1.1,
                w,
            );
            // Push coordinates onto or next to the planes.
            match (rnd() * 6.0) as u32 {
                0 => c.x = vp.gx * c.w,
                1 => c.x = (-vp.gx * c.w).next_up(),
                2 => c.y = (vp.gy * c.w).next_down(),
                3 => c.z = -c.w,
                _ => {}
            }
            assert_eq!(vp.outcode(c), vp.outcode64(c.as_dvec4()), "{c}");
        }
    }

    /// Runs one batch of [`transform_batch`] (or its AVX2 build) over `p`.
    fn batch_out(
        p: &[Vec3],
        eye: Vec3,
        m: &Mat4,
        vp: &Viewport,
        level: Level,
    ) -> (Vec<ScreenVertex>, Vec<u8>) {
        let n = p.len();
        let (mut s, mut o) = (vec![ScreenVertex::default(); n], vec![0; n]);
        let b = Batch {
            p,
            s: &mut s,
            o: &mut o,
        };
        transform_batch_at(level, b, eye, m, vp);
        (s, o)
    }

    #[test]
    fn eight_wide_transform_equals_the_scalar_one_to_the_bit() {
        for format in [DepthFormat::D24, DepthFormat::D32fRev] {
            check_transform(Viewport::new(1920, 1080).with_depth(format, 0.1, 100.0));
        }
    }

    fn check_transform(vp: Viewport) {
        let mut rng = crate::scene::demo::Lcg::new(11u64);
        let mut rnd = || rng.next_f64() as f32;
        // A camera-like matrix (the eye-relative view-projection of a 60° camera).
        let cam = Mat4::perspective_rh_gl(1.0, 16.0 / 9.0, 0.1, 100.0)
            * Mat4::look_at_rh(Vec3::new(0.3, 0.2, 4.0), Vec3::ZERO, Vec3::Y);
        // A matrix whose clip coordinates are (x, y, 0.9 z, z): points can be put on a plane.
        let direct = Mat4::from_cols(Vec4::X, Vec4::Y, Vec4::new(0.0, 0.0, 0.9, 1.0), Vec4::ZERO);
        let mut p = Vec::new();
        for i in 0..20_000 {
            let v = Vec3::new(
                rnd() * 40.0 - 20.0,
                rnd() * 40.0 - 20.0,
                rnd() * 40.0 - 20.0,
            );
            p.push(match i % 11 {
                // On, or one step inside, a side plane of the direct matrix (w = z).
                0 => Vec3::new(vp.gx * v.z, v.y, v.z),
                1 => Vec3::new((-vp.gx * v.z).next_up(), v.y, v.z),
                2 => Vec3::new(v.x, (vp.gy * v.z).next_down(), v.z),
                3 => Vec3::new(v.x, v.y, 0.0),
                4 => Vec3::new(f32::NAN, v.y, v.z),
                5 => Vec3::new(v.x, f32::INFINITY, v.z),
                6 => v * 1e30,
                7 => v * 1e-30,
                _ => v,
            });
        }
        for m in [cam, direct] {
            for eye in [Vec3::ZERO, Vec3::new(0.3, 0.2, 4.0)] {
                let want: Vec<_> = p.iter().map(|&q| transform_one(q, eye, &m, &vp)).collect();
                let bits = |s: ScreenVertex, o: u8| (s.x, s.y, s.z.to_bits(), s.inv_w.to_bits(), o);
                let mut builds: Vec<Level> = crate::simd::Simd::ALL.map(|s| s.level()).to_vec();
                builds.dedup();
                for level in builds {
                    // Odd lengths too, for the scalar tail.
                    for len in [p.len(), 8 * 3 + 5] {
                        let (s, o) = batch_out(&p[..len], eye, &m, &vp, level);
                        for i in 0..len {
                            let (ws, wo) = want[i];
                            assert_eq!(
                                bits(s[i], o[i]),
                                bits(ws, wo),
                                "vertex {i} {:?} {level:?}",
                                p[i]
                            );
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn outcodes_flag_each_plane_and_nan() {
        let vp = Viewport::new(100, 100);
        assert_eq!(vp.outcode(Vec4::new(0.0, 0.0, 0.0, 1.0)), 0);
        assert_eq!(vp.outcode(Vec4::new(0.0, 0.0, -2.0, 1.0)), OUT_NEAR);
        assert_eq!(vp.outcode(Vec4::new(0.0, 0.0, 2.0, 1.0)), OUT_FAR);
        assert_eq!(vp.outcode(Vec4::new(-1000.0, 0.0, 0.0, 1.0)), OUT_LEFT);
        assert_eq!(vp.outcode(Vec4::new(0.0, 1000.0, 0.0, 1.0)), OUT_TOP);
        assert_eq!(
            vp.outcode(Vec4::new(f32::NAN, 0.0, 0.0, 1.0)),
            OUT_NONFINITE
        );
        assert_eq!(
            vp.outcode(Vec4::new(0.0, 0.0, 0.0, f32::INFINITY)),
            OUT_NONFINITE
        );
        // Just inside the guard band is inside.
        assert_eq!(vp.outcode(Vec4::new(vp.gx, 0.0, 0.0, 1.0)), 0);
    }
}
