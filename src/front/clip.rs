//! Stage 2, clipping and primitive assembly: a clip-space triangle to a convex polygon inside
//! the near and far planes and the guard band, then a fan of triangles.
//!
//! Rules that keep meshes watertight across clipping (Giesen, "A trip through the graphics
//! pipeline", part 5):
//! * a vertex inside every plane leaves the clipper bit for bit unchanged;
//! * an edge is cut from the end nearer the plane (the inside end on a tie), a choice that
//!   depends only on the edge and the plane, so cutting `AB` and `BA` gives the same point;
//! * the planes are applied in one fixed order ([`CLIP_ORDER`]), to every polygon that needs any
//!   clipping;
//! * the inside test is the same expression as the vertex phase's outcode.
//!
//! x and y are clipped only against the guard band, so on-screen triangles almost never need
//! it. A vertex cut by the near (far) plane is put exactly on it (`z = -w`, resp. `z = w`), so its
//! window depth is exactly 0 (1).
//!
//! Bound: six planes add at most one vertex each to a convex polygon, so the output has at most
//! [`MAX_CLIPPED_VERTICES`] = 9 vertices, a fan of at most 7 triangles. A polygon that rounding
//! makes exceed this is dropped.
//!
//! Every vertex carries its barycentric weights relative to the source triangle, so set-up can
//! interpolate the source vertices' attributes without the clipper knowing what they are.
//!
//! Plane distances and the clipper's arithmetic are f64: a product of two f32 is exact there, so
//! the inside test is exact up to one rounding and nothing overflows for any finite input (D3D11
//! requires inputs up to ±FLT_MAX/16 to never produce NaN or Inf). A vertex whose f32 clip
//! coordinates overflowed is re-transformed in f64 by the caller.

use glam::{DVec3, DVec4};

use crate::front::viewport::{plane_distance, Viewport, CLIP_ORDER};
use crate::limits::MAX_CLIPPED_VERTICES;

/// A polygon vertex: clip-space position and weights of the source triangle's corners.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClipVertex {
    /// Clip-space position.
    pub pos: DVec4,
    /// Barycentric weights of the source triangle's three vertices (sum 1).
    pub bary: DVec3,
    /// `Some(i)` if this is the source triangle's corner `i`, unchanged.
    pub original: Option<u8>,
}

/// The clipper's output: a convex polygon, in the winding of the input.
#[derive(Clone, Debug)]
pub struct Polygon {
    verts: [ClipVertex; CAP],
    len: usize,
}

/// Room for the intermediate polygons; more than [`MAX_CLIPPED_VERTICES`] is dropped at the end.
pub(crate) const CAP: usize = 16;

impl Default for Polygon {
    fn default() -> Self {
        Polygon {
            verts: [ClipVertex {
                pos: DVec4::ZERO,
                bary: DVec3::ZERO,
                original: None,
            }; CAP],
            len: 0,
        }
    }
}

impl Polygon {
    /// The vertices.
    pub fn vertices(&self) -> &[ClipVertex] {
        &self.verts[..self.len]
    }

    /// The fan `(0, i, i+1)` as vertex triples.
    pub fn fan(&self) -> impl Iterator<Item = [ClipVertex; 3]> + '_ {
        let v = self.vertices();
        (1..v.len().saturating_sub(1)).map(move |i| [v[0], v[i], v[i + 1]])
    }
}

/// Clips a triangle; returns false if nothing is left (or the input is not finite).
pub fn clip_triangle(tri: [DVec4; 3], vp: &Viewport, out: &mut Polygon) -> bool {
    let mut a = Polygon::default();
    let ids = [DVec3::X, DVec3::Y, DVec3::Z];
    let (gx, gy) = (vp.gx as f64, vp.gy as f64);
    for i in 0..3 {
        if !tri[i].is_finite() {
            out.len = 0;
            return false;
        }
        a.verts[i] = ClipVertex {
            pos: tri[i],
            bary: ids[i],
            original: Some(i as u8),
        };
    }
    a.len = 3;
    let mut b = Polygon::default();
    let (mut src, mut dst) = (&mut a, &mut b);
    for plane in CLIP_ORDER {
        let mut d = [0.0f64; CAP];
        let mut any_out = false;
        for (di, v) in d.iter_mut().zip(&src.verts[..src.len]) {
            *di = plane_distance(plane, v.pos, gx, gy);
            any_out |= *di < 0.0;
        }
        if !any_out {
            continue;
        }
        dst.len = 0;
        for i in 0..src.len {
            let j = if i + 1 == src.len { 0 } else { i + 1 };
            let (vi, vj) = (src.verts[i], src.verts[j]);
            let (di, dj) = (d[i], d[j]);
            let (in_i, in_j) = (di >= 0.0, dj >= 0.0);
            if in_i {
                if dst.len == CAP {
                    out.len = 0;
                    return false;
                }
                dst.verts[dst.len] = vi;
                dst.len += 1;
            }
            // A cut at an inside end lying exactly on the plane would repeat that vertex.
            let on_plane = if in_i { di == 0.0 } else { dj == 0.0 };
            if in_i != in_j && !on_plane {
                // From the end nearer the plane (the inside one on a tie): the parameter is then
                // at most 1/2, so the cut keeps the precision of the near end even when the far
                // end is 10^38 times bigger, and the choice depends only on the edge and the
                // plane, so AB and BA give the same point.
                let (inside, outside, d_in, d_out) = if in_i {
                    (vi, vj, di, dj)
                } else {
                    (vj, vi, dj, di)
                };
                let (p, q, dp, dq) = if d_in <= -d_out {
                    (inside, outside, d_in, d_out)
                } else {
                    (outside, inside, d_out, d_in)
                };
                let t = dp / (dp - dq);
                let mut pos = p.pos + (q.pos - p.pos) * t;
                match plane {
                    0 => pos.z = -pos.w,
                    1 => pos.z = pos.w,
                    _ => {}
                }
                if dst.len == CAP || !pos.is_finite() {
                    out.len = 0;
                    return false;
                }
                dst.verts[dst.len] = ClipVertex {
                    pos,
                    bary: p.bary + (q.bary - p.bary) * t,
                    original: None,
                };
                dst.len += 1;
            }
        }
        std::mem::swap(&mut src, &mut dst);
        if src.len < 3 {
            out.len = 0;
            return false;
        }
    }
    if src.len > MAX_CLIPPED_VERTICES {
        out.len = 0;
        return false;
    }
    out.verts[..src.len].copy_from_slice(&src.verts[..src.len]);
    out.len = src.len;
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    fn vp() -> Viewport {
        Viewport::new(64, 64)
    }

    fn v(x: f64, y: f64, z: f64, w: f64) -> DVec4 {
        DVec4::new(x, y, z, w)
    }

    /// Inside the clip volume widened by the guard band, up to rounding relative to `scale`, the
    /// magnitude of the input coordinates.
    fn inside_scaled(c: DVec4, vp: &Viewport, scale: f64) -> bool {
        let tol = 1e-12 * scale;
        c.z >= -c.w - tol
            && c.z <= c.w + tol
            && c.x.abs() <= vp.gx as f64 * c.w + tol
            && c.y.abs() <= vp.gy as f64 * c.w + tol
    }

    fn inside(c: DVec4, vp: &Viewport) -> bool {
        // Exact for near/far (vertices are put on the plane); a hair of rounding on the sides.
        let tol = 1e-9 * c.w.abs().max(1.0);
        c.z >= -c.w
            && c.z <= c.w
            && c.x.abs() <= vp.gx as f64 * c.w + tol
            && c.y.abs() <= vp.gy as f64 * c.w + tol
    }

    #[test]
    fn inside_triangle_passes_unchanged() {
        let t = [
            v(-0.5, -0.5, 0.1, 1.0),
            v(0.5, -0.5, 0.2, 1.0),
            v(0.0, 0.5, 0.3, 1.0),
        ];
        let mut p = Polygon::default();
        assert!(clip_triangle(t, &vp(), &mut p));
        let pos: Vec<DVec4> = p.vertices().iter().map(|v| v.pos).collect();
        assert_eq!(pos, t.to_vec());
        assert!(p
            .vertices()
            .iter()
            .enumerate()
            .all(|(i, v)| v.original == Some(i as u8)));
    }

    #[test]
    fn near_plane_cut_lands_on_the_plane_and_keeps_inside_vertices() {
        let t = [
            v(0.0, 0.0, -3.0, 1.0),
            v(0.5, 0.0, 0.0, 1.0),
            v(0.0, 0.5, 0.5, 1.0),
        ];
        let mut p = Polygon::default();
        assert!(clip_triangle(t, &vp(), &mut p));
        assert_eq!(p.vertices().len(), 4);
        for c in p.vertices() {
            assert!(inside(c.pos, &vp()), "{c:?}");
            assert!((c.bary.x + c.bary.y + c.bary.z - 1.0).abs() < 1e-12);
            let recon = t[0] * c.bary.x + t[1] * c.bary.y + t[2] * c.bary.z;
            assert!(
                (recon - c.pos).abs().max_element() < 1e-12,
                "{recon} vs {}",
                c.pos
            );
        }
        assert!(p
            .vertices()
            .iter()
            .any(|c| c.pos == t[1] && c.original == Some(1)));
        assert_eq!(
            p.vertices().iter().filter(|c| c.pos.z == -c.pos.w).count(),
            2
        );
    }

    #[test]
    fn outside_triangle_is_empty_and_nan_is_dropped() {
        let mut p = Polygon::default();
        let behind = [
            v(0.0, 0.0, -3.0, 1.0),
            v(0.5, 0.0, -3.0, 1.0),
            v(0.0, 0.5, -3.0, 1.0),
        ];
        assert!(!clip_triangle(behind, &vp(), &mut p));
        let nan = [
            v(f64::NAN, 0.0, 0.0, 1.0),
            v(0.5, 0.0, 0.0, 1.0),
            v(0.0, 0.5, 0.0, 1.0),
        ];
        assert!(!clip_triangle(nan, &vp(), &mut p));
    }

    #[test]
    fn huge_triangle_is_cut_to_the_guard_band_within_the_bound() {
        let vp = vp();
        for s in [1e6, 1e20, 3e38] {
            let t = [
                v(-s, -s, 0.0, 1.0),
                v(s, -s, 0.5, 1.0),
                v(0.0, s, -2.0, 1.0),
            ];
            let mut p = Polygon::default();
            assert!(clip_triangle(t, &vp, &mut p), "scale {s}");
            assert!(p.vertices().len() <= MAX_CLIPPED_VERTICES);
            for c in p.vertices() {
                assert!(inside(c.pos, &vp), "{c:?}");
            }
        }
    }

    #[test]
    fn shared_edge_is_cut_at_the_same_point_from_both_sides() {
        let vp = vp();
        let a = v(0.0, 0.0, -3.0, 1.0);
        let b = v(0.3, 0.7, 0.5, 1.0);
        let c = v(0.9, -0.2, 0.1, 1.0);
        let d = v(-0.8, 0.1, 0.2, 1.0);
        let (mut p, mut q) = (Polygon::default(), Polygon::default());
        assert!(clip_triangle([a, b, c], &vp, &mut p));
        assert!(clip_triangle([b, a, d], &vp, &mut q));
        let cut: Vec<DVec4> = p
            .vertices()
            .iter()
            .filter(|x| x.pos.z == -x.pos.w && x.bary.z == 0.0)
            .map(|x| x.pos)
            .collect();
        assert_eq!(cut.len(), 1);
        assert!(q.vertices().iter().any(|x| x.pos == cut[0]));
    }

    proptest::proptest! {
        #[test]
        fn clipped_output_is_inside_bounded_and_keeps_originals(
            c in proptest::array::uniform3(proptest::array::uniform4(-1e4f64..1e4)),
            scale in proptest::sample::select(vec![1e-3, 1.0, 1e3, 1e30]),
        ) {
            let vp = Viewport::new(97, 61);
            let t = c.map(|v| DVec4::new(v[0], v[1], v[2], v[3].abs() * 0.01 + v[3]) * scale);
            let mut p = Polygon::default();
            let mag = t.iter().map(|v| v.abs().max_element()).fold(0.0, f64::max);
            if clip_triangle(t, &vp, &mut p) {
                proptest::prop_assert!(p.vertices().len() >= 3 && p.vertices().len() <= MAX_CLIPPED_VERTICES);
                for v in p.vertices() {
                    proptest::prop_assert!(inside_scaled(v.pos, &vp, mag), "{:?}", v);
                    if let Some(i) = v.original {
                        proptest::prop_assert_eq!(v.pos, t[i as usize]);
                        proptest::prop_assert_eq!(vp.outcode64(v.pos), 0);
                    }
                }
            }
        }
    }
}
