//! Stage 2, clipping and primitive assembly: a clip-space triangle to a convex polygon inside
//! the near and far planes and the guard band, then a fan of triangles.
//!
//! Rules that keep meshes watertight across clipping (Giesen, "A trip through the graphics
//! pipeline", part 5):
//! * a vertex inside every plane leaves the clipper bit for bit unchanged;
//! * an edge is always cut from its inside end, so cutting `AB` and `BA` gives the same point;
//! * the planes are applied in one fixed order, to every polygon that needs any clipping;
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

use crate::limits::MAX_CLIPPED_VERTICES;
use crate::vertex::Viewport;
use glam::{Vec3, Vec4};

/// A polygon vertex: clip-space position and weights of the source triangle's corners.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClipVertex {
    /// Clip-space position.
    pub pos: Vec4,
    /// Barycentric weights of the source triangle's three vertices (sum 1).
    pub bary: Vec3,
}

/// The clipper's output: a convex polygon, in the winding of the input.
#[derive(Clone, Debug)]
pub struct Polygon {
    verts: [ClipVertex; CAP],
    len: usize,
}

/// Room for the intermediate polygons; more than [`MAX_CLIPPED_VERTICES`] is dropped at the end.
const CAP: usize = 16;

impl Default for Polygon {
    fn default() -> Self {
        Polygon {
            verts: [ClipVertex {
                pos: Vec4::ZERO,
                bary: Vec3::ZERO,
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

/// The planes in their fixed order: near, far, left, right, bottom, top. Signed distance,
/// inside when `>= 0`. The vertex phase's outcode is defined by the same expressions.
#[inline]
pub fn plane_distance(plane: usize, c: Vec4, gx: f32, gy: f32) -> f32 {
    match plane {
        0 => c.z + c.w,
        1 => c.w - c.z,
        2 => c.x + gx * c.w,
        3 => gx * c.w - c.x,
        4 => c.y + gy * c.w,
        _ => gy * c.w - c.y,
    }
}

/// Number of clip planes.
pub const PLANES: usize = 6;

/// Clips a triangle; returns false if nothing is left (or the input is not finite).
pub fn clip_triangle(tri: [Vec4; 3], vp: &Viewport, out: &mut Polygon) -> bool {
    let mut a = Polygon::default();
    let ids = [Vec3::X, Vec3::Y, Vec3::Z];
    for i in 0..3 {
        if !tri[i].is_finite() {
            out.len = 0;
            return false;
        }
        a.verts[i] = ClipVertex {
            pos: tri[i],
            bary: ids[i],
        };
    }
    a.len = 3;
    let mut b = Polygon::default();
    let (mut src, mut dst) = (&mut a, &mut b);
    for plane in 0..PLANES {
        let mut d = [0.0f32; CAP];
        let mut any_out = false;
        for (di, v) in d.iter_mut().zip(&src.verts[..src.len]) {
            *di = plane_distance(plane, v.pos, vp.gx, vp.gy);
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
            if in_i != in_j {
                // Always from the inside end, so AB and BA give the same point.
                let (p, q, dp, dq) = if in_i {
                    (vi, vj, di, dj)
                } else {
                    (vj, vi, dj, di)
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
    use crate::vertex::OUT_NONFINITE;

    fn vp() -> Viewport {
        Viewport::new(64, 64)
    }

    fn inside(c: Vec4, vp: &Viewport) -> bool {
        // Exact for near/far (vertices are put on the plane); a hair of rounding on the sides.
        let tol = 1e-5 * c.w.abs().max(1.0);
        c.z >= -c.w
            && c.z <= c.w
            && c.x.abs() <= vp.gx * c.w + tol
            && c.y.abs() <= vp.gy * c.w + tol
    }

    #[test]
    fn inside_triangle_passes_unchanged() {
        let t = [
            Vec4::new(-0.5, -0.5, 0.1, 1.0),
            Vec4::new(0.5, -0.5, 0.2, 1.0),
            Vec4::new(0.0, 0.5, 0.3, 1.0),
        ];
        let mut p = Polygon::default();
        assert!(clip_triangle(t, &vp(), &mut p));
        let v: Vec<Vec4> = p.vertices().iter().map(|v| v.pos).collect();
        assert_eq!(v, t.to_vec());
    }

    #[test]
    fn near_plane_cut_lands_on_the_plane_and_keeps_inside_vertices() {
        let t = [
            Vec4::new(0.0, 0.0, -3.0, 1.0), // behind near
            Vec4::new(0.5, 0.0, 0.0, 1.0),
            Vec4::new(0.0, 0.5, 0.5, 1.0),
        ];
        let mut p = Polygon::default();
        assert!(clip_triangle(t, &vp(), &mut p));
        assert_eq!(p.vertices().len(), 4);
        for v in p.vertices() {
            assert!(v.pos.z >= -v.pos.w, "{v:?}");
            assert!(inside(v.pos, &vp()));
            assert!((v.bary.x + v.bary.y + v.bary.z - 1.0).abs() < 1e-6);
            // Position equals the barycentric combination of the source corners.
            let recon = t[0] * v.bary.x + t[1] * v.bary.y + t[2] * v.bary.z;
            assert!(
                (recon - v.pos).abs().max_element() < 1e-5,
                "{recon} vs {}",
                v.pos
            );
        }
        assert!(p.vertices().contains(&ClipVertex {
            pos: t[1],
            bary: Vec3::Y
        }));
        assert!(p.vertices().iter().any(|v| v.pos.z == -v.pos.w));
    }

    #[test]
    fn outside_triangle_is_empty_and_nan_is_dropped() {
        let mut p = Polygon::default();
        let behind = [
            Vec4::new(0.0, 0.0, -3.0, 1.0),
            Vec4::new(0.5, 0.0, -3.0, 1.0),
            Vec4::new(0.0, 0.5, -3.0, 1.0),
        ];
        assert!(!clip_triangle(behind, &vp(), &mut p));
        let nan = [
            Vec4::new(f32::NAN, 0.0, 0.0, 1.0),
            Vec4::new(0.5, 0.0, 0.0, 1.0),
            Vec4::new(0.0, 0.5, 0.0, 1.0),
        ];
        assert_eq!(vp().outcode(nan[0]), OUT_NONFINITE);
        assert!(!clip_triangle(nan, &vp(), &mut p));
    }

    #[test]
    fn huge_triangle_is_cut_to_the_guard_band_within_the_bound() {
        let v = vp();
        let t = [
            Vec4::new(-1e6, -1e6, 0.0, 1.0),
            Vec4::new(1e6, -1e6, 0.5, 1.0),
            Vec4::new(0.0, 1e6, -2.0, 1.0),
        ];
        let mut p = Polygon::default();
        assert!(clip_triangle(t, &v, &mut p));
        assert!(p.vertices().len() <= MAX_CLIPPED_VERTICES);
        for c in p.vertices() {
            assert!(inside(c.pos, &v), "{c:?}");
        }
    }

    #[test]
    fn shared_edge_is_cut_at_the_same_point_from_both_sides() {
        let v = vp();
        let a = Vec4::new(0.0, 0.0, -3.0, 1.0);
        let b = Vec4::new(0.3, 0.7, 0.5, 1.0);
        let c = Vec4::new(0.9, -0.2, 0.1, 1.0);
        let d = Vec4::new(-0.8, 0.1, 0.2, 1.0);
        let (mut p, mut q) = (Polygon::default(), Polygon::default());
        assert!(clip_triangle([a, b, c], &v, &mut p));
        assert!(clip_triangle([b, a, d], &v, &mut q));
        let cut: Vec<Vec4> = p
            .vertices()
            .iter()
            .filter(|x| x.pos.z == -x.pos.w && x.bary.z == 0.0)
            .map(|x| x.pos)
            .collect();
        assert_eq!(cut.len(), 1);
        assert!(q.vertices().iter().any(|x| x.pos == cut[0]));
    }
}
