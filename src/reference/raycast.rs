//! The accuracy reference: a primary-ray caster over the same scene.
//!
//! One ray through each pixel centre, from the eye, against a BVH built with the binned surface
//! area heuristic. The ray/triangle test is the watertight algorithm of Woop, Benthin and Wald
//! (JCGT 2013): vertices are translated to the ray origin and sheared so the ray runs along +z,
//! then three 2D edge functions decide the hit. A shared edge gives the two triangles edge
//! functions of exactly opposite sign, so no ray slips between them. All of it in f64, with
//! bounding boxes rounded outwards, so no traversal step can miss a hit.
//!
//! Hits are accepted where the rasterizer draws: view depth within `[near, far]`. The nearest
//! hit wins; equal distances go to the triangle submitted first (the rasterizer's `LESS` test
//! keeps the first of equal depths too). Cut-out (`map_d`) texels below alpha 0.5 are passed
//! through, as the rasterizer discards them.
//!
//! The hit's barycentric weights are exact perspective-correct weights, so the caster fills the
//! same g-buffer and runs the same deferred shading as the rasterizer: images compare 1:1.

use glam::{DVec3, Vec3};

use crate::scene::texture::sample_bilinear;
use crate::scene::Scene;

/// A BVH node: a box and either two children (`count == 0`, left child at `first`, right at
/// `first + 1`) or `count` triangles from `first` in [`Bvh::order`].
#[derive(Clone, Copy, Debug, Default)]
struct Node {
    min: [f32; 3],
    max: [f32; 3],
    first: u32,
    count: u32,
}

/// A bounding volume hierarchy over a scene's triangles.
#[derive(Clone, Debug)]
pub struct Bvh {
    nodes: Vec<Node>,
    /// Triangle indices in leaf order.
    order: Vec<u32>,
    triangles: usize,
}

const BINS: usize = 16;
const LEAF_MAX: usize = 4;

#[derive(Clone, Copy)]
struct Aabb {
    min: DVec3,
    max: DVec3,
}

impl Aabb {
    const EMPTY: Aabb = Aabb {
        min: DVec3::splat(f64::INFINITY),
        max: DVec3::splat(f64::NEG_INFINITY),
    };
    fn grow(&mut self, o: &Aabb) {
        self.min = self.min.min(o.min);
        self.max = self.max.max(o.max);
    }
    fn area(&self) -> f64 {
        let d = (self.max - self.min).max(DVec3::ZERO);
        2.0 * (d.x * d.y + d.y * d.z + d.z * d.x)
    }
}

/// Rounds a box outwards to f32, so the f32 box contains the f64 one.
fn to_f32_box(b: &Aabb) -> ([f32; 3], [f32; 3]) {
    let down = |v: f64| {
        let f = v as f32;
        if f as f64 > v {
            f.next_down()
        } else {
            f
        }
    };
    let up = |v: f64| {
        let f = v as f32;
        if (f as f64) < v {
            f.next_up()
        } else {
            f
        }
    };
    (
        [down(b.min.x), down(b.min.y), down(b.min.z)],
        [up(b.max.x), up(b.max.y), up(b.max.z)],
    )
}

impl Bvh {
    /// Builds the hierarchy (binned SAH, 16 bins, leaves of up to 4 triangles). Triangles with a
    /// non-finite corner or an out-of-range index are left out.
    pub fn build(scene: &Scene) -> Bvh {
        let nv = scene.positions.len();
        let mut boxes = Vec::with_capacity(scene.triangles.len());
        let mut order = Vec::with_capacity(scene.triangles.len());
        for (i, t) in scene.triangles.iter().enumerate() {
            if t.iter().any(|&v| v as usize >= nv) {
                continue;
            }
            let p = t.map(|v| scene.positions[v as usize].as_dvec3());
            if !p.iter().all(|v| v.is_finite()) {
                continue;
            }
            boxes.push(Aabb {
                min: p[0].min(p[1]).min(p[2]),
                max: p[0].max(p[1]).max(p[2]),
            });
            order.push(i as u32);
        }
        let mut nodes = vec![Node::default()];
        if order.is_empty() {
            return Bvh {
                nodes,
                order,
                triangles: scene.triangles.len(),
            };
        }
        // Boxes indexed like `order`; both are permuted together.
        let mut stack = vec![(0usize, 0usize, order.len())];
        while let Some((node, lo, hi)) = stack.pop() {
            let mut bb = Aabb::EMPTY;
            let mut cb = Aabb::EMPTY;
            for b in &boxes[lo..hi] {
                bb.grow(b);
                let c = (b.min + b.max) * 0.5;
                cb.grow(&Aabb { min: c, max: c });
            }
            let (bmin, bmax) = to_f32_box(&bb);
            nodes[node].min = bmin;
            nodes[node].max = bmax;
            let n = hi - lo;
            let split = if n <= LEAF_MAX {
                None
            } else {
                best_split(&boxes[lo..hi], &cb, bb.area() * n as f64)
            };
            let Some((axis, pos)) = split else {
                nodes[node].first = lo as u32;
                nodes[node].count = n as u32;
                continue;
            };
            // Partition by centroid.
            let (mut i, mut j) = (lo, hi);
            while i < j {
                let c = (boxes[i].min[axis] + boxes[i].max[axis]) * 0.5;
                if c < pos {
                    i += 1;
                } else {
                    j -= 1;
                    boxes.swap(i, j);
                    order.swap(i, j);
                }
            }
            let mid = if i == lo || i == hi { lo + n / 2 } else { i };
            let left = nodes.len();
            nodes.push(Node::default());
            nodes.push(Node::default());
            nodes[node].first = left as u32;
            nodes[node].count = 0;
            stack.push((left, lo, mid));
            stack.push((left + 1, mid, hi));
        }
        Bvh {
            nodes,
            order,
            triangles: scene.triangles.len(),
        }
    }

    /// Number of triangles of the scene it was built for.
    pub fn triangle_count(&self) -> usize {
        self.triangles
    }

    /// The nearest hit of a ray `org + t·dir` with `t` in `[tmin, tmax]`.
    pub fn intersect(
        &self,
        scene: &Scene,
        org: DVec3,
        dir: DVec3,
        tmin: f64,
        tmax: f64,
    ) -> Option<Hit> {
        if self.order.is_empty() {
            return None;
        }
        let ray = Ray::new(org, dir);
        let inv = DVec3::ONE / dir;
        let mut best: Option<Hit> = None;
        let mut tmax = tmax;
        let mut stack = [0u32; 64];
        let mut sp = 1;
        while sp > 0 {
            sp -= 1;
            let node = &self.nodes[stack[sp] as usize];
            if !slab(node, org, inv, tmin, tmax) {
                continue;
            }
            if node.count > 0 {
                for k in node.first..node.first + node.count {
                    let src = self.order[k as usize];
                    if let Some(h) = ray.triangle(scene, src, tmin, tmax) {
                        let better = match &best {
                            None => true,
                            Some(b) => h.t < b.t || (h.t == b.t && h.src < b.src),
                        };
                        if better && alpha_keeps(scene, &h) {
                            tmax = h.t;
                            best = Some(h);
                        }
                    }
                }
            } else if sp + 2 <= stack.len() {
                // Visit the nearer child first: push it last.
                let (a, b) = (node.first, node.first + 1);
                let na = &self.nodes[a as usize];
                let nb = &self.nodes[b as usize];
                let ca = (na.min[0] + na.max[0]) as f64 * dir.x
                    + (na.min[1] + na.max[1]) as f64 * dir.y
                    + (na.min[2] + na.max[2]) as f64 * dir.z;
                let cb = (nb.min[0] + nb.max[0]) as f64 * dir.x
                    + (nb.min[1] + nb.max[1]) as f64 * dir.y
                    + (nb.min[2] + nb.max[2]) as f64 * dir.z;
                let (near, far) = if ca <= cb { (a, b) } else { (b, a) };
                stack[sp] = far;
                stack[sp + 1] = near;
                sp += 2;
            }
        }
        best
    }
}

/// Chooses the binned-SAH split plane; `None` when no split beats a leaf.
fn best_split(boxes: &[Aabb], cb: &Aabb, leaf_cost: f64) -> Option<(usize, f64)> {
    let mut best: Option<(f64, usize, f64)> = None;
    for axis in 0..3 {
        let (lo, hi) = (cb.min[axis], cb.max[axis]);
        if hi <= lo {
            continue;
        }
        let scale = BINS as f64 / (hi - lo);
        let mut bins = [(Aabb::EMPTY, 0usize); BINS];
        for b in boxes {
            let c = (b.min[axis] + b.max[axis]) * 0.5;
            let i = (((c - lo) * scale) as usize).min(BINS - 1);
            bins[i].0.grow(b);
            bins[i].1 += 1;
        }
        // Sweep from the right, then evaluate from the left.
        let mut right = [(0.0f64, 0usize); BINS];
        let (mut acc, mut cnt) = (Aabb::EMPTY, 0);
        for i in (1..BINS).rev() {
            acc.grow(&bins[i].0);
            cnt += bins[i].1;
            right[i] = (acc.area(), cnt);
        }
        let (mut acc, mut cnt) = (Aabb::EMPTY, 0);
        for i in 0..BINS - 1 {
            acc.grow(&bins[i].0);
            cnt += bins[i].1;
            let (ra, rc) = right[i + 1];
            if cnt == 0 || rc == 0 {
                continue;
            }
            let cost = acc.area() * cnt as f64 + ra * rc as f64;
            if best.is_none_or(|b| cost < b.0) {
                best = Some((cost, axis, lo + (i + 1) as f64 / scale));
            }
        }
    }
    // Traversal costs about one triangle test per level; prefer leaves when the split is no win.
    best.filter(|b| b.0 < leaf_cost).map(|b| (b.1, b.2))
}

/// Conservative ray/box test in f64 against an outward-rounded f32 box.
#[inline]
fn slab(n: &Node, org: DVec3, inv: DVec3, tmin: f64, tmax: f64) -> bool {
    let mut t0 = tmin;
    let mut t1 = tmax;
    for a in 0..3 {
        let (lo, hi) = (n.min[a] as f64, n.max[a] as f64);
        let (mut near, mut far) = ((lo - org[a]) * inv[a], (hi - org[a]) * inv[a]);
        if near > far {
            std::mem::swap(&mut near, &mut far);
        }
        // A zero direction component gives ±inf or NaN (0 · inf): NaN must not reject.
        if near.is_nan() || far.is_nan() {
            if org[a] < lo || org[a] > hi {
                return false;
            }
            continue;
        }
        // Widen by a few ulps: the f64 divisions above round.
        t0 = t0.max(near - near.abs() * 4.0 * f64::EPSILON);
        t1 = t1.min(far + far.abs() * 4.0 * f64::EPSILON);
        if t0 > t1 {
            return false;
        }
    }
    true
}

/// A ray hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Ray parameter of the hit.
    pub t: f64,
    /// Source triangle.
    pub src: u32,
    /// Barycentric weights of the triangle's three corners.
    pub bary: DVec3,
}

/// A ray prepared for the watertight test.
struct Ray {
    org: DVec3,
    kx: usize,
    ky: usize,
    kz: usize,
    sx: f64,
    sy: f64,
    sz: f64,
}

impl Ray {
    fn new(org: DVec3, dir: DVec3) -> Ray {
        let a = dir.abs();
        let kz = if a.x >= a.y && a.x >= a.z {
            0
        } else if a.y >= a.z {
            1
        } else {
            2
        };
        let mut kx = (kz + 1) % 3;
        let mut ky = (kx + 1) % 3;
        if dir[kz] < 0.0 {
            std::mem::swap(&mut kx, &mut ky);
        }
        Ray {
            org,
            kx,
            ky,
            kz,
            sx: dir[kx] / dir[kz],
            sy: dir[ky] / dir[kz],
            sz: 1.0 / dir[kz],
        }
    }

    /// The watertight test of Woop, Benthin and Wald.
    #[inline]
    fn triangle(&self, scene: &Scene, src: u32, tmin: f64, tmax: f64) -> Option<Hit> {
        let t = scene.triangles[src as usize];
        let [a, b, c] = t.map(|v| scene.positions[v as usize].as_dvec3() - self.org);
        let (kx, ky, kz) = (self.kx, self.ky, self.kz);
        let ax = a[kx] - self.sx * a[kz];
        let ay = a[ky] - self.sy * a[kz];
        let bx = b[kx] - self.sx * b[kz];
        let by = b[ky] - self.sy * b[kz];
        let cx = c[kx] - self.sx * c[kz];
        let cy = c[ky] - self.sy * c[kz];
        let u = cx * by - cy * bx;
        let v = ax * cy - ay * cx;
        let w = bx * ay - by * ax;
        if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
            return None;
        }
        let det = u + v + w;
        if det == 0.0 || !det.is_finite() {
            return None;
        }
        let tt = (u * a[kz] + v * b[kz] + w * c[kz]) * self.sz / det;
        if !(tt >= tmin && tt <= tmax) {
            return None;
        }
        Some(Hit {
            t: tt,
            src,
            bary: DVec3::new(u, v, w) / det,
        })
    }
}

/// False when the hit lands on a cut-out texel (alpha below 0.5) of a `map_d` material.
///
/// Always bilinear, whatever [`crate::scene::texture::Filter`] the frame uses (as the rasterizer's
/// alpha test is): the cut-out decision is a coverage test, not a colour, so it must stay the
/// same edge in every renderer and filter; a mip-mapped alpha would thin or thicken cut-outs
/// with distance.
fn alpha_keeps(scene: &Scene, h: &Hit) -> bool {
    let m = &scene.materials[scene.material_of(h.src as usize) as usize];
    let (Some(tex), Some(tc)) = (m.alpha_map, scene.texcoords.as_ref()) else {
        return true;
    };
    let [i0, i1, i2] = scene.triangles[h.src as usize].map(|v| v as usize);
    let b: Vec3 = h.bary.as_vec3();
    let uv = tc[i0] * b.x + tc[i1] * b.y + tc[i2] * b.z;
    sample_bilinear(&scene.textures[tex as usize], uv).w >= 0.5
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_the_nearest_triangle_and_its_weights() {
        let mut s = crate::Scene::from_triangles(
            vec![
                Vec3::new(-1.0, -1.0, 0.0),
                Vec3::new(1.0, -1.0, 0.0),
                Vec3::new(0.0, 1.0, 0.0),
                Vec3::new(-1.0, -1.0, 1.0),
                Vec3::new(1.0, -1.0, 1.0),
                Vec3::new(0.0, 1.0, 1.0),
            ],
            vec![[0, 1, 2], [3, 4, 5]],
        )
        .unwrap();
        // Many more to make a real tree.
        for i in 0..200 {
            let x = (i % 20) as f32 * 0.1 - 5.0;
            let y = (i / 20) as f32 * 0.1 + 5.0;
            let base = s.positions.len() as u32;
            s.positions.extend([
                Vec3::new(x, y, 0.0),
                Vec3::new(x + 0.05, y, 0.0),
                Vec3::new(x, y + 0.05, 0.0),
            ]);
            s.triangles.push([base, base + 1, base + 2]);
        }
        s.normals = crate::scene::Normals::PerTriangle(crate::scene::face_normals(
            &s.positions,
            &s.triangles,
        ));
        let bvh = Bvh::build(&s);
        let h = bvh
            .intersect(
                &s,
                DVec3::new(0.0, 0.0, 5.0),
                DVec3::new(0.0, 0.0, -1.0),
                0.0,
                100.0,
            )
            .unwrap();
        assert_eq!(h.src, 1);
        assert!((h.t - 4.0).abs() < 1e-12);
        assert!(
            (h.bary - DVec3::new(0.25, 0.25, 0.5)).abs().max_element() < 1e-12,
            "{}",
            h.bary
        );
        // Behind tmin: the far one.
        let h = bvh
            .intersect(
                &s,
                DVec3::new(0.0, 0.0, 5.0),
                DVec3::new(0.0, 0.0, -1.0),
                4.5,
                100.0,
            )
            .unwrap();
        assert_eq!(h.src, 0);
        // Every small triangle is found through the tree.
        for i in 0..200u32 {
            let x = (i % 20) as f64 * 0.1 - 5.0 + 0.01;
            let y = (i / 20) as f64 * 0.1 + 5.0 + 0.01;
            let h = bvh.intersect(
                &s,
                DVec3::new(x, y, 3.0),
                DVec3::new(0.0, 0.0, -1.0),
                0.0,
                100.0,
            );
            assert_eq!(h.map(|h| h.src), Some(2 + i));
        }
    }

    #[test]
    fn rays_through_a_shared_edge_hit_exactly_one_side_or_both_never_none() {
        // Two triangles sharing the diagonal of a square; rays exactly along it.
        let s = crate::Scene::from_triangles(
            vec![
                Vec3::new(0.0, 0.0, 0.0),
                Vec3::new(1.0, 0.0, 0.0),
                Vec3::new(1.0, 1.0, 0.0),
                Vec3::new(0.0, 1.0, 0.0),
            ],
            vec![[0, 1, 2], [0, 2, 3]],
        )
        .unwrap();
        let bvh = Bvh::build(&s);
        let org = DVec3::new(0.3, -0.2, 2.0);
        for i in 0..=1000 {
            let p = DVec3::splat(i as f64 / 1000.0 * 0.999 + 0.0005).with_z(0.0);
            let h = bvh.intersect(&s, org, p - org, 0.0, 10.0);
            assert!(h.is_some(), "ray {i} slipped through the shared edge");
        }
    }
}
