//! The on-tile g-buffer: the attributes of each pixel's nearest triangle, with only the channels
//! the scene needs, filled from the tile's visibility buffer.
//!
//! | channel | bytes/px | present when |
//! |---|---:|---|
//! | depth (window) | 4 | always (it is the rasterizer's depth buffer, not a copy) |
//! | visibility id | 4 | always (the rasterizer's output) |
//! | normal | 12 | always |
//! | albedo | 12 | some material has a diffuse texture |
//! | material id | 2 | more than one material is used |
//! | view depth `w` | 4 | the scene has point lights or specular materials (position needed) |
//!
//! Filling from the visibility buffer interpolates attributes once per pixel, for the visible
//! triangle only, however much overdraw the tile had. A smooth normal comes from three
//! per-triangle planes ([`TriData::normal_planes`]), without the perspective division.

pub(crate) mod attrs;
pub(crate) mod lanes;
pub(crate) mod layout;
pub(crate) mod normals;

use glam::Vec3;

use crate::bins::grid::TileRect;
use crate::front::setup::TriAttr;
use crate::scene::texture::Filter;
use crate::scene::{Normals, Scene};
use crate::simd::{F8, I8};
use crate::tile::fetch::FrameTris;
use crate::tile::gbuffer::attrs::{sample_at, AttrCache, Cached, NormalPlanes, TriData};
use crate::tile::gbuffer::lanes::{columns8, lane_mask, normalize_or_zero8, put8, put8x3};
use crate::tile::gbuffer::layout::{GBufferLayout, Sample};
use crate::tile::gbuffer::normals::{run_length, NormalLanes, TriLanes};
use crate::tile::raster::{TileRaster, NO_TRIANGLE};

/// One tile's g-buffer channels (SoA, `size × size`, row-major).
#[derive(Clone, Debug)]
pub struct GBuffer {
    size: usize,
    /// The layout the buffers were last filled with.
    pub layout: GBufferLayout,
    /// Unit normal, world space (zero where the normal is degenerate). Where no triangle
    /// is, every channel holds what an earlier tile left: readers check the visibility
    /// buffer first.
    pub normal: [Vec<f32>; 3],
    /// Linear albedo (empty unless `layout.albedo`).
    pub albedo: [Vec<f32>; 3],
    /// Material index (empty unless `layout.material`).
    pub material: Vec<u16>,
    /// Clip-space w = distance along the view axis (empty unless `layout.view_depth`).
    pub view_depth: Vec<f32>,
}

impl GBuffer {
    /// Empty channels for tiles of `size` pixels; they grow to the layout on first fill.
    pub fn new(size: usize) -> GBuffer {
        GBuffer {
            size,
            layout: GBufferLayout {
                albedo: false,
                material: false,
                view_depth: false,
                filter: Filter::Bilinear,
            },
            normal: [Vec::new(), Vec::new(), Vec::new()],
            albedo: [Vec::new(), Vec::new(), Vec::new()],
            material: Vec::new(),
            view_depth: Vec::new(),
        }
    }

    /// Sizes the channels for a layout (no-op when they already fit).
    pub fn prepare(&mut self, layout: GBufferLayout) {
        let n = self.size * self.size;
        let grow = |v: &mut Vec<f32>, on: bool| {
            if on && v.len() != n {
                v.resize(n, 0.0);
            }
        };
        for c in 0..3 {
            grow(&mut self.normal[c], true);
            grow(&mut self.albedo[c], layout.albedo);
        }
        grow(&mut self.view_depth, layout.view_depth);
        if layout.material && self.material.len() != n {
            self.material.resize(n, 0);
        }
        self.layout = layout;
    }

    /// Interpolates the visible triangle's attributes at every covered pixel of the tile, in
    /// the lanes `F` (the dispatcher's choice, see `crate::simd`).
    #[inline(always)]
    pub(crate) fn fill_v<F: F8>(
        &mut self,
        layout: GBufferLayout,
        rect: &TileRect,
        raster: &TileRaster,
        tris: &FrameTris<'_>,
        scene: &Scene,
    ) {
        self.prepare(layout);
        let s = self.size;
        // Flat normals and no channel that varies across a triangle: every pixel of a triangle
        // gets the same values, so neighbours that share the triangle reuse them.
        let flat = matches!(scene.normals, Normals::PerTriangle(_)) && !layout.needs_weights();
        let gpr = s / crate::simd::LANES;
        let mut cache = AttrCache::default();
        let groups = (rect.w as usize).div_ceil(crate::simd::LANES);
        // Groups wholly on the image (the last may be cut by its right edge).
        let whole = rect.w as usize / crate::simd::LANES;
        for y in 0..rect.h as usize {
            let mut gx = 0;
            while gx < groups {
                let group = raster.vis[y * gpr + gx];
                let ids = group.to_array();
                let first = ids[0] as u32;
                // Eight pixels of one triangle (or none): skip, or one 8-wide pass. A fast path
                // the masked loop below would also cover, at more instructions per group.
                let same = F::I::from_wide(group).cmp_eq(F::I::splat(ids[0])).all();
                if same && first == NO_TRIANGLE {
                    gx += 1;
                    continue;
                }
                let (i, px0, py) = (
                    y * s + gx * 8,
                    rect.x0 + (gx * 8) as i32,
                    rect.y0 + y as i32,
                );
                if same && gx < whole {
                    // The following groups of the same triangle, in one pass that sets up its
                    // constants once.
                    let run = run_length::<F>(&raster.vis, y * gpr, gx, whole, ids[0]);
                    match cache.get(first, tris, scene, layout, flat) {
                        Cached::Flat(c) => {
                            for g in 0..run {
                                self.store8::<F>(i + g * 8, c, 0xff);
                            }
                        }
                        // Smooth normals: interpolate the 8 pixels together.
                        Cached::Attr(a, d, np) => self.write_run::<F>(i, a, d, np, px0, py, run),
                        Cached::None => {}
                    }
                    gx += run;
                    continue;
                }
                // Several triangles (or some background, or the image's right edge): the
                // lanes of each triangle together, 8 wide, stored under their mask.
                let lanes = F::I::from_wide(group);
                let on_image = (rect.w as usize - gx * 8).min(8);
                let mut todo = !lanes.cmp_eq(F::I::splat(NO_TRIANGLE as i32)).move_mask()
                    & ((1u32 << on_image) - 1);
                while todo != 0 {
                    let id = ids[todo.trailing_zeros() as usize];
                    let bits = lanes.cmp_eq(F::I::splat(id)).move_mask() & todo;
                    todo &= !bits;
                    match cache.get(id as u32, tris, scene, layout, flat) {
                        Cached::Flat(c) => self.store8::<F>(i, c, bits),
                        Cached::Attr(a, d, np) => self.write8::<F>(i, a, d, np, px0, py, bits),
                        Cached::None => {}
                    }
                }
                gx += 1;
            }
        }
    }

    /// [`GBuffer::write8`] of `groups` whole groups of one triangle from pixel index `i`
    /// (pixels `px0 ..` of row `py`), its constants splatted once for all of them.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn write_run<F: F8>(
        &mut self,
        i: usize,
        a: &TriAttr,
        d: &TriData<'_>,
        np: &NormalPlanes,
        px0: i32,
        py: i32,
        groups: usize,
    ) {
        if self.layout.albedo {
            for g in 0..groups {
                self.write8::<F>(i + g * 8, a, d, np, px0 + (g * 8) as i32, py, 0xff);
            }
            return;
        }
        let (material, all) = (d.material, F::splat(0.0));
        if self.layout.needs_weights() {
            let lanes = TriLanes::<F>::new(a, d, np, py);
            for g in 0..groups {
                let (n, w, _) = lanes.at(px0 + (g * 8) as i32);
                self.put_group::<F>(i + g * 8, n, w, material, all, 0xff);
            }
            return;
        }
        let lanes = NormalLanes::<F>::new(a, d, np, py);
        if !self.layout.material {
            // Normals alone: the run's spans of the three planes are checked once, not per
            // group.
            let n = groups * 8;
            let [n0, n1, n2] = &mut self.normal;
            let (Some(x), Some(y), Some(z)) = (
                n0.get_mut(i..i + n),
                n1.get_mut(i..i + n),
                n2.get_mut(i..i + n),
            ) else {
                return;
            };
            // Smooth or flat decided once for the run, not per group. The pixel columns
            // stepped by 8: exact (integers below 2^24), so each `fx` is `NormalLanes::fx`'s.
            let mut px = columns8::<F>(px0);
            let mut put = |g: usize, v: [F; 3]| {
                put8(x, g * 8, v[0], all, 0xff);
                put8(y, g * 8, v[1], all, 0xff);
                put8(z, g * 8, v[2], all, 0xff);
            };
            if lanes.smooth {
                for g in 0..groups {
                    put(g, normalize_or_zero8(lanes.eval(px - lanes.x_ref)));
                    px = px + F::splat(8.0);
                }
            } else {
                let v = normalize_or_zero8(lanes.face);
                for g in 0..groups {
                    put(g, v);
                }
            }
        } else {
            for g in 0..groups {
                let n = lanes.normal(lanes.fx(px0 + (g * 8) as i32));
                self.put_group::<F>(i + g * 8, n, all, material, all, 0xff);
            }
        }
    }

    /// 8 consecutive pixels `(px0.., py)` of one triangle: the weights and normals of
    /// [`TriAttr::weights`] and [`TriData::sample`] 8 at a time, with their operations in their
    /// order, so every value equals the scalar one (the forward path, which is scalar, must
    /// match the deferred one to the bit).
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn write8<F: F8>(
        &mut self,
        i: usize,
        a: &TriAttr,
        d: &TriData<'_>,
        np: &NormalPlanes,
        px0: i32,
        py: i32,
        bits: u32,
    ) {
        let layout = self.layout;
        let mask = lane_mask::<F>(bits);
        if !layout.needs_weights() {
            let lanes = NormalLanes::<F>::new(a, d, np, py);
            let n = lanes.normal(lanes.fx(px0));
            self.put_group::<F>(i, n, F::splat(0.0), d.material, mask, bits);
            return;
        }
        let lanes = TriLanes::<F>::new(a, d, np, py);
        let (n, w, [b0, b1, b2]) = lanes.at(px0);
        self.put_group::<F>(i, n, w, d.material, mask, bits);
        if layout.albedo {
            let (b0, b1, b2) = (b0.to_array(), b1.to_array(), b2.to_array());
            // The LOD (mip-mapped texture only) is the scalar `TriData::lod`, as the forward
            // path computes it; the branch is per triangle.
            let mut put = |l: usize, al: Vec3| {
                self.albedo[0][i + l] = al.x;
                self.albedo[1][i + l] = al.y;
                self.albedo[2][i + l] = al.z;
            };
            for l in (0..8).filter(|l| bits >> l & 1 != 0) {
                let b = Vec3::new(b0[l], b1[l], b2[l]);
                if d.needs_lod() {
                    put(l, d.albedo_lod(b, d.lod(a, px0 + l as i32, py)));
                } else {
                    put(l, d.albedo(b));
                }
            }
        }
    }

    /// The normals `n` (and view depth `w`, material `material`, as the layout has them) of
    /// the lanes `bits` (`mask` as floats) of the group at pixel index `i`.
    #[inline(always)]
    fn put_group<F: F8>(&mut self, i: usize, n: [F; 3], w: F, material: u32, mask: F, bits: u32) {
        let layout = self.layout;
        put8x3(&mut self.normal, i, n, mask, bits);
        if layout.material {
            if let Some(m) = self.material.get_mut(i..i + 8) {
                for (l, m) in m.iter_mut().enumerate() {
                    if bits >> l & 1 != 0 {
                        *m = material as u16;
                    }
                }
            }
        }
        if layout.view_depth {
            put8(&mut self.view_depth, i, w, mask, bits);
        }
    }

    /// [`GBuffer::store`] of one sample to the pixels `i + l` of the set lanes `l` of `bits`.
    #[inline(always)]
    fn store8<F: F8>(&mut self, i: usize, s: &Sample, bits: u32) {
        let layout = self.layout;
        let mask = lane_mask::<F>(bits);
        let (x, y, z) = (s.normal.x, s.normal.y, s.normal.z);
        let n = [F::splat(x), F::splat(y), F::splat(z)];
        put8x3(&mut self.normal, i, n, mask, bits);
        if layout.material {
            if let Some(m) = self.material.get_mut(i..i + 8) {
                for (l, m) in m.iter_mut().enumerate() {
                    if bits >> l & 1 != 0 {
                        *m = s.material as u16;
                    }
                }
            }
        }
        if layout.view_depth {
            put8(&mut self.view_depth, i, F::splat(s.view_depth), mask, bits);
        }
        if layout.albedo {
            for k in 0..3 {
                put8(&mut self.albedo[k], i, F::splat(s.albedo[k]), mask, bits);
            }
        }
    }

    #[inline]
    fn store(&mut self, i: usize, s: &Sample) {
        let layout = self.layout;
        self.normal[0][i] = s.normal.x;
        self.normal[1][i] = s.normal.y;
        self.normal[2][i] = s.normal.z;
        if layout.material {
            self.material[i] = s.material as u16;
        }
        if layout.view_depth {
            self.view_depth[i] = s.view_depth;
        }
        if layout.albedo {
            self.albedo[0][i] = s.albedo.x;
            self.albedo[1][i] = s.albedo.y;
            self.albedo[2][i] = s.albedo.z;
        }
    }

    /// Writes pixel `i` from the source triangle `src`, the perspective-correct weights `b` of
    /// its corners and the view depth `w`. Call [`GBuffer::prepare`] first.
    ///
    /// This is the ray caster's path: it has no screen-space planes, so a mip-mapped texture is
    /// sampled at LOD 0 (level 0, i.e. bilinear). The ray caster is the supersampled reference:
    /// it point-samples the texture per ray, and with many rays per pixel that average is the
    /// ground truth for minification.
    #[inline]
    pub fn write(&mut self, i: usize, scene: &Scene, src: usize, b: Vec3, w: f32) {
        let s = sample_at(scene, self.layout, src, b, w);
        self.store(i, &s);
    }
}

#[cfg(test)]
mod tests {
    use glam::Vec2;

    use super::*;
    use crate::front::setup::Plane;
    use crate::scene::{Lights, Material, SceneBuilder};
    use crate::tile::gbuffer::normals::NormalTri;

    #[test]
    fn normal_setups_in_lanes_equal_the_scalar_ones_to_the_bit() {
        let mut next = crate::xorshift64(0x853c_49e6_748f_ea9bu64);
        let vp = crate::front::viewport::Viewport::new(640, 360);
        let mut b = SceneBuilder::new();
        let nv = 300;
        let mut screen = Vec::new();
        for k in 0..nv {
            // A few normals repeated (flat triangles, not smooth), the rest all different.
            let n = if k % 7 == 0 {
                Vec3::Y
            } else {
                Vec3::new(next() as f32, next() as f32, next() as f32).normalize()
            };
            b.vertex(Vec3::new(k as f32, 0.0, 0.0), Some(n), None);
            // Corners near each other (lanes) and now and then far apart (scalar).
            let spread = if k % 13 == 0 { 1 << 22 } else { 1 << 12 };
            screen.push(crate::front::viewport::ScreenVertex {
                x: (next() % spread) as i32 - spread as i32 / 2,
                y: (next() % spread) as i32 - spread as i32 / 2,
                z: (next() % 1000) as f32 / 999.0,
                inv_w: 0.01 + (next() % 4096) as f32 / 97.0,
            });
        }
        let m = b.material(Material::default());
        for t in 0..400u32 {
            let v = if t % 9 == 0 {
                [0, 7, 14] // three equal normals
            } else {
                [0; 3].map(|_| (next() % nv as u64) as u32)
            };
            b.triangle(v, m);
        }
        let scene = b.build(Lights::scene_spec()).unwrap();
        assert!(matches!(scene.normals, Normals::PerVertex(_)));
        let verts = crate::front::vertex::Vertices {
            outcode: vec![0; screen.len()],
            screen,
        };
        for shift in [[0, 0], [37, -90]] {
            let tris = FrameTris {
                chunks: &[],
                scene: &scene,
                verts: &verts,
                vp,
                shift,
            };
            let (mut lanes, mut checked) = (0, 0);
            for round in 0..200 {
                let len = 1 + round % 8;
                // Mostly triangles, some stored ids (none here) and ids past the scene.
                let ids: Vec<u32> = (0..len)
                    .map(|_| match next() % 16 {
                        0 => crate::bins::chunk::STORED | 3,
                        1 => 400 + (next() % 50) as u32,
                        _ => (next() % 400) as u32,
                    })
                    .collect();
                let mut got = [None; 8];
                let mut seen = 0u32;
                NormalTri::set_up8::<wide::f32x8>(&ids, &tris, &scene, |l, t| {
                    got[l] = t;
                    seen |= 1 << l;
                });
                assert_eq!(seen, (1 << len) - 1, "every lane handed out once");
                #[cfg(target_arch = "x86_64")]
                if crate::simd::has_avx2() {
                    let mut avx = [None; 8];
                    // SAFETY: `has_avx2()` returned true.
                    unsafe {
                        crate::simd::avx2::run(|| {
                            NormalTri::set_up8::<crate::simd::avx2::F>(
                                &ids,
                                &tris,
                                &scene,
                                |l, t| avx[l] = t,
                            )
                        })
                    };
                    assert_eq!(format!("{avx:?}"), format!("{got:?}"), "AVX2 lanes");
                }
                for (l, &id) in ids.iter().enumerate() {
                    let want = NormalTri::set_up(id, &tris, &scene);
                    // Bit for bit: `{:?}` tells -0.0 from 0.0.
                    assert_eq!(format!("{:?}", got[l]), format!("{want:?}"), "id {id}");
                    checked += 1;
                    lanes += want.is_some() as usize;
                }
            }
            assert!(
                checked > 800 && lanes > 500,
                "{checked} checked, {lanes} set up"
            );
        }
    }

    /// One textured triangle (texture `size`², uv corners `tc`).
    fn scene(size: u32, tc: [Vec2; 3]) -> Scene {
        let mut b = SceneBuilder::new();
        let t = b.texture(crate::scene::demo::checker(size, 4, [255; 3], [0; 3]));
        let m = b.material(Material {
            diffuse_map: Some(t),
            ..Material::default()
        });
        let v = [0, 1, 2]
            .map(|k| b.vertex(Vec3::new(k as f32, (k * k) as f32, 0.0), None, Some(tc[k])));
        b.triangle(v, m);
        b.build(Lights::scene_spec()).unwrap()
    }

    fn attr(w: Plane, b1: Plane, b2: Plane) -> TriAttr {
        TriAttr {
            src: 0,
            w,
            b1,
            b2,
            x_ref: 3.5,
            y_ref: -2.0,
        }
    }

    /// Planes of a triangle seen in perspective (1/w varies across it).
    fn perspective_attr() -> TriAttr {
        let p = |c, dx, dy| Plane { c, dx, dy };
        attr(
            p(0.5, 0.004, -0.006),
            p(0.1, 0.01, 0.003),
            p(0.2, -0.002, 0.008),
        )
    }

    fn layout(filter: Filter) -> GBufferLayout {
        GBufferLayout {
            filter,
            ..GBufferLayout::full()
        }
    }

    #[test]
    fn lod_of_an_affine_mapping_is_log2_of_the_texel_step() {
        let tc = [Vec2::ZERO, Vec2::X, Vec2::Y];
        let s = scene(64, tc);
        let d = TriData::new(&s, layout(Filter::Mip), 0);
        assert!(d.needs_lod());
        // 1/w constant: β1 grows 1/16 per pixel in x, β2 1/32 per pixel in y → 4 and 2 texels.
        let one = Plane {
            c: 1.0,
            dx: 0.0,
            dy: 0.0,
        };
        let a = attr(
            one,
            Plane {
                c: 0.1,
                dx: 1.0 / 16.0,
                dy: 0.0,
            },
            Plane {
                c: 0.2,
                dx: 0.0,
                dy: 1.0 / 32.0,
            },
        );
        for (px, py) in [(0, 0), (5, 9), (-3, 2)] {
            assert!((d.lod(&a, px, py) - 2.0).abs() < 1e-5);
        }
        // Other filters need no LOD and report 0.
        for f in [Filter::Bilinear, Filter::Nearest] {
            let d = TriData::new(&s, layout(f), 0);
            assert!(!d.needs_lod());
            assert_eq!(d.lod(&a, 1, 1), 0.0);
        }
    }

    #[test]
    fn lod_under_perspective_matches_numerical_derivatives() {
        let tc = [
            Vec2::new(0.1, 0.3),
            Vec2::new(2.5, -0.4),
            Vec2::new(-1.0, 3.0),
        ];
        let s = scene(32, tc);
        let d = TriData::new(&s, layout(Filter::Mip), 0);
        let a = perspective_attr();
        let uv = |fx: f64, fy: f64| {
            let e = |p: &Plane| p.c as f64 + p.dx as f64 * fx + p.dy as f64 * fy;
            let q = e(&a.w);
            let (b1, b2) = (e(&a.b1) / q, e(&a.b2) / q);
            let b0 = 1.0 - b1 - b2;
            let u = tc[0].x as f64 * b0 + tc[1].x as f64 * b1 + tc[2].x as f64 * b2;
            let v = tc[0].y as f64 * b0 + tc[1].y as f64 * b1 + tc[2].y as f64 * b2;
            (u * 32.0, v * 32.0)
        };
        for (px, py) in [(0, 0), (10, 4), (-20, 15), (30, -10)] {
            let (fx, fy) = (px as f64 - 3.5, py as f64 + 2.0);
            let h = 1e-4;
            let len = |a: (f64, f64), b: (f64, f64)| {
                ((a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)).sqrt() / (2.0 * h)
            };
            let lx = len(uv(fx + h, fy), uv(fx - h, fy));
            let ly = len(uv(fx, fy + h), uv(fx, fy - h));
            let want = lx.max(ly).log2();
            let got = d.lod(&a, px, py) as f64;
            assert!((got - want).abs() < 1e-3, "({px}, {py}): {got} vs {want}");
        }
    }

    /// A flat triangle (the scene has no vertex normals), whose normal is not interpolated,
    /// so `sample_px` equals `sample` at the pixel's weights to the bit; a smooth one's normal
    /// differs by rounding (`normal_planes_give_the_weighted_normal_in_both_paths`).
    #[test]
    fn sample_px_of_a_flat_triangle_is_sample_at_the_pixels_weights_and_lod() {
        let tc = [Vec2::ZERO, Vec2::new(8.0, 0.0), Vec2::new(0.0, 8.0)];
        let s = scene(64, tc);
        let a = perspective_attr();
        for f in Filter::ALL {
            let d = TriData::new(&s, layout(f), 0);
            let np = d.normal_planes(&a);
            for (px, py) in [(0, 0), (7, 3), (-9, 12)] {
                let (b, w) = a.weights(px, py);
                let key = |s: Sample| (s.normal, s.albedo, s.material, s.view_depth);
                let got = key(d.sample_px(&a, &np, px, py));
                assert_eq!(got, key(d.sample_lod(b, w, d.lod(&a, px, py))));
                if f != Filter::Mip {
                    assert_eq!(got, key(d.sample(b, w)));
                }
                // The mixed-group path's 8-lane face normal.
                let lanes = NormalLanes::<wide::f32x8>::new(&a, &d, &np, py);
                let n = lanes.normal(lanes.fx(px)).map(|v| v.to_array()[0]);
                assert_eq!(Vec3::from_array(n), got.0, "({px}, {py})");
            }
        }
    }

    /// One triangle with the vertex normals `n`.
    fn smooth_scene(n: [Vec3; 3]) -> Scene {
        let mut b = SceneBuilder::new();
        let m = b.material(Material::default());
        let v =
            [0, 1, 2].map(|k| b.vertex(Vec3::new(k as f32, (k * k) as f32, 0.0), Some(n[k]), None));
        b.triangle(v, m);
        b.build(Lights::scene_spec()).unwrap()
    }

    /// In a smooth scene, a triangle whose three corner normals are bitwise equal is not
    /// interpolated: every pixel gets that normal normalized (which the interpolation gives
    /// only up to rounding). One corner off by one bit makes it smooth again.
    #[test]
    fn equal_corner_normals_are_not_interpolated_in_a_smooth_scene() {
        let n = Vec3::new(0.3, 0.4, 1.2);
        let off = Vec3::new(n.x, f32::from_bits(n.y.to_bits() + 1), n.z);
        let mut b = SceneBuilder::new();
        let m = b.material(Material::default());
        for (k, corners) in [[n; 3], [n, off, n]].into_iter().enumerate() {
            let v = [0, 1, 2].map(|i| {
                let p = Vec3::new(i as f32 + 3.0 * k as f32, (i * i) as f32, 0.0);
                b.vertex(p, Some(corners[i]), None)
            });
            b.triangle(v, m);
        }
        let s = b.build(Lights::scene_spec()).unwrap();
        assert!(matches!(s.normals, Normals::PerVertex(_)));
        let layout = GBufferLayout::for_scene(&s);
        let (flat, smooth) = (TriData::new(&s, layout, 0), TriData::new(&s, layout, 1));
        assert!(!flat.smooth && smooth.smooth);
        let a = perspective_attr();
        let (np, np_smooth) = (flat.normal_planes(&a), smooth.normal_planes(&a));
        let want = n.normalize_or_zero();
        for (px, py) in [(0, 0), (7, 3), (-9, 12), (30, -4)] {
            let (fx, fy) = (px as f32 - a.x_ref, py as f32 - a.y_ref);
            assert_eq!(flat.normal_at(&np, fx, fy), want, "({px}, {py})");
            let lanes = NormalLanes::<wide::f32x8>::new(&a, &flat, &np, py);
            for l in 0..8 {
                let v = lanes.normal(lanes.fx(px)).map(|v| v.to_array()[l]);
                assert_eq!(Vec3::from_array(v), want, "({px} + {l}, {py})");
            }
            let (b, w) = a.weights(px, py);
            assert_eq!(flat.sample(b, w).normal, want);
            // Interpolated, the nearly equal corners give nearly the same normal.
            let got = smooth.normal_at(&np_smooth, fx, fy);
            assert!((got - want).length() < 1e-6, "({px}, {py}): {got}");
        }
    }

    /// The normal from the normal planes is the weighted sum of the corner normals,
    /// normalized (the division by `1/w` it leaves out is a positive scale), and the 8-wide
    /// fill computes it to the bit as the scalar `normal_at` does.
    #[test]
    fn normal_planes_give_the_weighted_normal_in_both_paths() {
        let n = [
            Vec3::new(0.0, 0.0, 1.0),
            Vec3::new(0.6, 0.0, 0.8),
            Vec3::new(-0.2, 0.9, 0.3),
        ];
        let s = smooth_scene(n);
        let d = TriData::new(&s, GBufferLayout::for_scene(&s), 0);
        let a = perspective_attr();
        let np = d.normal_planes(&a);
        for py in [-7, 0, 5, 13] {
            let lanes = TriLanes::<wide::f32x8>::new(&a, &d, &np, py);
            for px0 in [-16, 0, 9, 8150] {
                let simd = lanes.at(px0).0.map(|v| v.to_array());
                // A run's columns stepped by 8 give `fx`'s offsets to the bit.
                let alone = NormalLanes::<wide::f32x8>::new(&a, &d, &np, py);
                let mut px = columns8::<wide::f32x8>(px0);
                for k in 0..4 {
                    let stepped = (px - alone.x_ref).to_array().map(f32::to_bits);
                    let direct = alone.fx(px0 + 8 * k).to_array().map(f32::to_bits);
                    assert_eq!(stepped, direct, "row {py}, {px0} + 8 * {k}");
                    px += wide::f32x8::splat(8.0);
                }
                // The mixed-group path's normals, without the weight planes: the same bits.
                let alone = alone.normal(alone.fx(px0));
                assert_eq!(alone.map(|v| v.to_array()), simd, "row {py}, {px0}");
                for (l, px) in (px0..px0 + 8).enumerate() {
                    let (fx, fy) = (px as f32 - a.x_ref, py as f32 - a.y_ref);
                    let got = d.normal_at(&np, fx, fy);
                    assert_eq!(
                        [got.x, got.y, got.z].map(f32::to_bits),
                        [simd[0][l], simd[1][l], simd[2][l]].map(f32::to_bits),
                        "pixel ({px}, {py})"
                    );
                    let (b, _) = a.weights(px, py);
                    let want = (n[0] * b.x + n[1] * b.y + n[2] * b.z).normalize();
                    assert!(
                        (got - want).length() < 1e-5,
                        "pixel ({px}, {py}): {got} vs {want}"
                    );
                }
            }
        }
    }

    /// [`normalize_or_zero8`] in the lanes `F` of the triples `t`, as bits.
    #[inline(always)]
    fn normalized8<F: F8>(t: &[[f32; 3]; 8]) -> [[u32; 8]; 3] {
        let v = [0, 1, 2].map(|k| F::new(std::array::from_fn(|l| t[l][k])));
        normalize_or_zero8(v).map(|c| c.to_array().map(f32::to_bits))
    }

    #[test]
    fn normalize8_is_glams_normalize_or_zero_to_the_bit() {
        // Every triple of signed zeros, subnormals, squares that underflow or overflow,
        // infinities, NaN and plain values: the forward path normalizes with glam, the
        // deferred one with these lanes, and they must agree.
        let vals = [
            0.0,
            -0.0,
            1.0,
            -2.5,
            0.3,
            3e-39,
            1e-20,
            1e20,
            3e38,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
        ];
        let mut triples = Vec::new();
        for &x in &vals {
            for &y in &vals {
                for &z in &vals {
                    triples.push([x, y, z]);
                }
            }
        }
        for chunk in triples.chunks_exact(8) {
            let t: &[[f32; 3]; 8] = chunk.try_into().unwrap();
            let want: [[u32; 8]; 3] = std::array::from_fn(|k| {
                std::array::from_fn(|l| Vec3::from(t[l]).normalize_or_zero()[k].to_bits())
            });
            assert_eq!(normalized8::<wide::f32x8>(t), want, "{t:?}");
            #[cfg(target_arch = "x86_64")]
            if crate::simd::has_avx2() {
                // SAFETY: `has_avx2()` returned true.
                let got =
                    unsafe { crate::simd::avx2::run(|| normalized8::<crate::simd::avx2::F>(t)) };
                assert_eq!(got, want, "AVX2 lanes, {t:?}");
            }
        }
    }
}
