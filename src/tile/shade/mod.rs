//! Stage 6, deferred shading per tile: Lambert and Blinn-Phong from an ambient term,
//! directional lights and point lights, read from the tile's g-buffer.
//!
//! Point lights are culled twice. Per frame, each light's bounding sphere is projected to a
//! conservative screen rectangle and the light is binned to the tiles under it (counting sort,
//! like triangles). Per tile, a binned light whose view-depth range `[d - r, d + r]` misses the
//! depth range of the tile's covered pixels is skipped. Neither test can drop a light that
//! reaches a pixel: the rectangle bounds the sphere's projection and the depth range bounds the
//! sphere.
//!
//! Colour: `emissive + albedo · (ambient + Σ diffuse) + specular · Σ highlights`, per pixel.

pub(crate) mod flat;
pub(crate) mod lanes;
pub(crate) mod lights;

use glam::Vec3;

use crate::bins::grid::TileRect;
use crate::scene::texture::{encode8, Encoding};
use crate::scene::{Material, Scene};
use crate::simd::{F8, I8};
use crate::tile::gbuffer::layout::Sample;
use crate::tile::gbuffer::GBuffer;
use crate::tile::raster::{TileRaster, NO_TRIANGLE};
use crate::tile::shade::lanes::{group8, lit};
use crate::tile::shade::lights::{FrameLights, TileLights};
use crate::tile::window::TileWindow;

/// A tile's linear colour, one plane per channel (SoA, so shading and resolve run 8 pixels at a
/// time); `a` is 1 where something was drawn and 0 where the background shows.
#[derive(Clone, Debug, Default)]
pub struct TileColor {
    /// Red, green, blue and coverage planes, `size × size` each, row-major.
    pub planes: [Vec<f32>; 4],
}

impl TileColor {
    /// Planes for tiles of `size` pixels.
    pub fn new(size: usize) -> TileColor {
        TileColor {
            planes: std::array::from_fn(|_| vec![0.0; size * size]),
        }
    }
    /// Clears to "nothing drawn".
    pub fn clear(&mut self) {
        for p in &mut self.planes {
            p.fill(0.0);
        }
    }
    /// Pixel `i` as `[r, g, b, covered]`.
    #[inline]
    pub fn get(&self, i: usize) -> [f32; 4] {
        [
            self.planes[0][i],
            self.planes[1][i],
            self.planes[2][i],
            self.planes[3][i],
        ]
    }
    /// Sets pixel `i`.
    #[inline]
    pub fn set(&mut self, i: usize, v: [f32; 4]) {
        for (p, v) in self.planes.iter_mut().zip(v) {
            p[i] = v;
        }
    }
}

/// Writes 8 consecutive values as one store (a slice `copy_from_slice` of this size becomes a
/// `memmove` call).
#[inline(always)]
pub fn store8(v: &mut [f32], i: usize, x: [f32; 8]) {
    if let Some(d) = v
        .get_mut(i..i + 8)
        .and_then(|s| <&mut [f32; 8]>::try_from(s).ok())
    {
        *d = x;
    }
}

/// Per-frame constants of the shader.
#[derive(Clone, Copy)]
pub struct ShadeParams<'a> {
    /// The scene (materials, lights).
    pub scene: &'a Scene,
    /// Output transfer function.
    pub encoding: Encoding,
    /// Colour of pixels no triangle covers.
    pub background: [u8; 4],
    /// No material has a specular term (tiles without point lights can then use the 8-wide
    /// directional shader).
    pub specular_free: bool,
    /// Some material emits: the directional shader then adds each pixel's material emission.
    pub emissive: bool,
}

impl<'a> ShadeParams<'a> {
    /// The parameters of a frame.
    pub fn new(scene: &'a Scene, encoding: Encoding, background: [u8; 4]) -> ShadeParams<'a> {
        ShadeParams {
            scene,
            encoding,
            background,
            specular_free: scene.materials.iter().all(|m| m.specular == Vec3::ZERO),
            emissive: scene.materials.iter().any(|m| m.emissive != Vec3::ZERO),
        }
    }
}

/// Shades one surface point at pixel `(px, py)` with the given point lights: linear colour.
#[inline]
pub fn shade_sample(
    scene: &Scene,
    lights: &FrameLights,
    list: &[u32],
    s: &Sample,
    px: f32,
    py: f32,
    positions: bool,
) -> Vec3 {
    let mat: &Material = &scene.materials[s.material as usize];
    let n = s.normal;
    let mut diffuse = scene.lights.ambient;
    let mut spec = Vec3::ZERO;
    let has_spec = mat.specular.max_element() > 0.0;
    let (pos, view) = if positions {
        let pos = (lights.dir0 + lights.dir_dx * px + lights.dir_dy * py) * s.view_depth;
        (pos, (-pos).normalize_or_zero())
    } else {
        (Vec3::ZERO, Vec3::ZERO)
    };
    for d in &scene.lights.directional {
        let ndl = n.dot(d.direction).max(0.0);
        diffuse += d.color * ndl;
        if has_spec && ndl > 0.0 {
            let hv = (d.direction + view).normalize_or_zero();
            spec += d.color * n.dot(hv).max(0.0).powf(mat.shininess);
        }
    }
    for &l in list {
        let pl = &lights.points[l as usize];
        let lv = pl.rel - pos;
        let d2 = lv.length_squared();
        let r2 = pl.radius * pl.radius;
        if d2 >= r2 {
            continue;
        }
        let d2c = d2.max(r2 * 1e-6);
        let ldir = lv * d2c.sqrt().recip();
        let ndl = n.dot(ldir);
        if ndl <= 0.0 {
            continue;
        }
        let f = d2 / r2;
        let win = (1.0 - f * f) * (1.0 - f * f);
        let e = pl.color * (win / d2c);
        diffuse += e * ndl;
        if has_spec {
            let hv = (ldir + view).normalize_or_zero();
            spec += e * n.dot(hv).max(0.0).powf(mat.shininess);
        }
    }
    mat.emissive + s.albedo * diffuse + mat.specular * spec
}

/// View-depth range `[lo, hi]` of the tile's covered pixels (`lo > hi` when none).
pub fn tile_depth_range(
    rect: &TileRect,
    raster: &TileRaster,
    g: &GBuffer,
    size: usize,
) -> (f32, f32) {
    let (mut lo, mut hi) = (f32::MAX, f32::MIN);
    for y in 0..rect.h as usize {
        for x in 0..rect.w as usize {
            if raster.vis_at(x, y) != NO_TRIANGLE {
                let d = g.view_depth[y * size + x];
                lo = lo.min(d);
                hi = hi.max(d);
            }
        }
    }
    (lo, hi)
}

/// Deferred shading of one tile from its g-buffer into `out` (`size × size` linear RGB, alpha 1
/// where covered, 0 where background).
#[allow(clippy::too_many_arguments)]
pub fn shade_tile(
    p: &ShadeParams<'_>,
    lights: &FrameLights,
    tl: &TileLights,
    rect: &TileRect,
    raster: &TileRaster,
    g: &GBuffer,
    size: usize,
    out: &mut TileColor,
) {
    let layout = g.layout;
    let scene = p.scene;
    let all: &[u32] = &[];
    if tl.total() == 0 && p.specular_free {
        shade_tile_directional(p, rect, raster, g, size, out);
        return;
    }
    for y in 0..rect.h as usize {
        for x in 0..rect.w as usize {
            let i = y * size + x;
            if raster.vis_at(x, y) == NO_TRIANGLE {
                out.set(i, [0.0; 4]);
                continue;
            }
            let material = if layout.material {
                g.material[i] as u32
            } else {
                0
            };
            let albedo = if layout.albedo {
                Vec3::new(g.albedo[0][i], g.albedo[1][i], g.albedo[2][i])
            } else {
                scene.materials[material as usize].diffuse
            };
            let s = Sample {
                normal: Vec3::new(g.normal[0][i], g.normal[1][i], g.normal[2][i]),
                albedo,
                material,
                view_depth: if layout.view_depth {
                    g.view_depth[i]
                } else {
                    0.0
                },
            };
            let list = if layout.view_depth {
                tl.for_depth(s.view_depth)
            } else {
                all
            };
            let (px, py) = ((rect.x0 as usize + x) as f32, (rect.y0 as usize + y) as f32);
            let c = shade_sample(scene, lights, list, &s, px, py, layout.view_depth);
            out.set(i, [c.x, c.y, c.z, 1.0]);
        }
    }
}

/// [`shade_tile`] for tiles lit only by the ambient term and directional lights, with no
/// specular material: 8 pixels at a time. The operations are [`shade_sample`]'s, in its order,
/// so the result is the same to the bit (forward shading, which uses the scalar code, must
/// match).
#[inline(always)]
pub(crate) fn shade_tile_directional(
    p: &ShadeParams<'_>,
    rect: &TileRect,
    raster: &TileRaster,
    g: &GBuffer,
    size: usize,
    out: &mut TileColor,
) {
    directional_groups::<wide::f32x8>(p, rect, raster, g, size, &mut PlaneSink { out, size });
}

/// What [`directional_groups`] hands each 8-pixel group (row `y`, group `gx`) to: `None`
/// where the whole group is background, else the lit linear colour and the lane mask of
/// covered pixels (background lanes hold garbage). A trait with `#[inline(always)]` methods
/// rather than a closure, so the AVX2 instance stays inlined into its entry point.
pub(crate) trait GroupSink<F: F8> {
    fn group(&mut self, y: usize, gx: usize, lit: Option<([F; 3], F::I)>);
}

/// Into the tile's colour planes (coverage in the fourth).
pub(crate) struct PlaneSink<'a> {
    out: &'a mut TileColor,
    size: usize,
}

impl<F: F8> GroupSink<F> for PlaneSink<'_> {
    #[inline(always)]
    fn group(&mut self, y: usize, gx: usize, lit: Option<([F; 3], F::I)>) {
        let i = y * self.size + gx * 8;
        match lit {
            None => {
                for p in &mut self.out.planes {
                    store8(p, i, [0.0; 8]);
                }
            }
            Some((rgb, covered)) => {
                // Background lanes: colour 0, coverage 0.
                let keep = covered.to_bits();
                let [p0, p1, p2, p3] = &mut self.out.planes;
                store8(p0, i, (rgb[0] & keep).to_array());
                store8(p1, i, (rgb[1] & keep).to_array());
                store8(p2, i, (rgb[2] & keep).to_array());
                store8(p3, i, (F::splat(1.0) & keep).to_array());
            }
        }
    }
}

/// Encoded into the tile's target rows.
pub(crate) struct TargetSink<'a, 'b> {
    rows: &'a mut TileWindow<'b, [u8; 4]>,
    enc: Encoding,
    bg: [u8; 4],
}

impl<F: F8> GroupSink<F> for TargetSink<'_, '_> {
    #[inline(always)]
    fn group(&mut self, y: usize, gx: usize, lit: Option<([F; 3], F::I)>) {
        let Some(row) = self.rows.get_mut(y) else {
            return;
        };
        let px = match lit {
            None => [self.bg; 8],
            Some((rgb, covered)) => encode8(self.enc, rgb, covered, self.bg),
        };
        put_pixels(row, gx, px);
    }
}

/// Writes group `gx` (pixels `8·gx ..`) of a target row.
#[inline(always)]
pub(crate) fn put_pixels(row: &mut [[u8; 4]], gx: usize, px: [[u8; 4]; 8]) {
    let x0 = gx * 8;
    // A whole group as one fixed-size store (a slice copy of run-time length is a memcpy
    // call per group); the right edge of the image takes what fits.
    if let Some(dst) = row
        .get_mut(x0..x0 + 8)
        .and_then(|d| <&mut [[u8; 4]; 8]>::try_from(d).ok())
    {
        *dst = px;
    } else if let Some(dst) = row.get_mut(x0..) {
        let n = dst.len().min(8);
        dst[..n].copy_from_slice(&px[..n]);
    }
}

/// The 8-wide directional shader over a tile's g-buffer, each group to `sink`.
#[inline(always)]
pub(crate) fn directional_groups<F: F8>(
    p: &ShadeParams<'_>,
    rect: &TileRect,
    raster: &TileRaster,
    g: &GBuffer,
    size: usize,
    sink: &mut impl GroupSink<F>,
) {
    let layout = g.layout;
    let gpr = size / crate::simd::LANES;
    for y in 0..rect.h as usize {
        for gx in 0..(rect.w as usize).div_ceil(8) {
            let i = y * size + gx * 8;
            let vis = F::I::from_wide(raster.vis[y * gpr + gx]);
            let empty = vis.cmp_eq(F::I::splat(NO_TRIANGLE as i32));
            if empty.all() {
                sink.group(y, gx, None);
                continue;
            }
            let n = [
                group8::<F>(&g.normal[0], i),
                group8::<F>(&g.normal[1], i),
                group8::<F>(&g.normal[2], i),
            ];
            // `if`, not `bool::then`: its closure is compiled out of line, without AVX2.
            let albedo = if layout.albedo {
                Some([
                    group8::<F>(&g.albedo[0], i),
                    group8::<F>(&g.albedo[1], i),
                    group8::<F>(&g.albedo[2], i),
                ])
            } else {
                None
            };
            // Empty lanes hold stale ids; `lit` looks them up with `get`, so they are harmless.
            let materials = layout
                .material
                .then(|| std::array::from_fn(|l| g.material[i + l]));
            let rgb = lit::<F>(p.scene, n, albedo, materials, p.emissive);
            sink.group(y, gx, Some((rgb, !empty)));
        }
    }
}

#[cfg(test)]
mod tests {
    use wide::{f32x8, i32x8};

    use super::*;
    use crate::renderer::queue::split_target;
    use crate::scene::DirectionalLight;
    use crate::target::Target;
    use crate::tile::gbuffer::layout::GBufferLayout;
    use crate::tile::shade::lanes::lit;
    use crate::tile::OneLight;

    /// The plain layout: no albedo, no material ids (the view depth does not matter).
    fn plain() -> GBufferLayout {
        GBufferLayout {
            albedo: false,
            material: false,
            view_depth: false,
            filter: crate::scene::texture::Filter::Bilinear,
        }
    }

    /// A scene of one coloured light and material, nothing drawn (the shader reads only its
    /// lights and materials).
    fn lit_scene() -> Scene {
        let mut s = Scene::new();
        s.materials[0].diffuse = Vec3::new(0.9, 0.55, 0.3);
        s.lights.ambient = Vec3::new(0.1, 0.2, 0.05);
        s.lights.directional = vec![DirectionalLight {
            direction: Vec3::new(0.3, -0.8, 0.52).normalize(),
            color: Vec3::new(1.2, 0.7, 0.95),
        }];
        s
    }

    /// A tile of `size` pixels whose visibility and normals come from `seed`: background
    /// lanes, whole empty groups, unit normals, and zero, huge, tiny, infinite and NaN ones.
    fn tile(size: usize, seed: u64) -> (TileRaster, GBuffer) {
        let mut x = seed;
        let mut next = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        let mut raster = TileRaster::new(size);
        for v in raster.vis.iter_mut() {
            let empty_group = next() % 5 == 0;
            *v = i32x8::new(std::array::from_fn(|_| {
                if empty_group || next() % 4 == 0 {
                    NO_TRIANGLE as i32
                } else {
                    (next() % 1000) as i32
                }
            }));
        }
        let mut g = GBuffer::new(size);
        g.prepare(plain());
        let special = [0.0, -0.0, 1e30, -1e-30, f32::INFINITY, f32::NAN, 1.0, -1.0];
        for i in 0..size * size {
            let r = next();
            let unit = |k: u64| ((r >> (k * 16)) & 0xffff) as f32 / 32768.0 - 1.0;
            let v = Vec3::new(unit(0), unit(1), unit(2)).normalize_or_zero();
            for (k, plane) in g.normal.iter_mut().enumerate() {
                plane[i] = if r >> 60 == 0 {
                    special[(r >> (8 * k)) as usize % special.len()]
                } else {
                    v[k]
                };
            }
        }
        (raster, g)
    }

    /// Shades one tile of a `w × h` image into a fresh buffer, with `one` or the general shader.
    fn shade(
        p: &ShadeParams<'_>,
        r: &TileRaster,
        g: &GBuffer,
        w: u32,
        h: u32,
        one: bool,
    ) -> Vec<[u8; 4]> {
        let size = r.size();
        let grid = crate::bins::grid::TileGrid::new(w, h, size as u32);
        let mut color = vec![[7u8; 4]; (w * h) as usize];
        let mut t = Target::new(w, h, &mut color, None).unwrap();
        let mut tiles = split_target(&mut t, &grid).unwrap();
        let rect = grid.rect(0);
        let rows = &mut tiles[0].color;
        if one {
            OneLight::<f32x8>::of(p, g.layout)
                .expect("the plain case")
                .groups(&rect, r, g, size, rows);
        } else {
            let mut sink = TargetSink {
                rows,
                enc: p.encoding,
                bg: p.background,
            };
            directional_groups::<f32x8>(p, &rect, r, g, size, &mut sink);
        }
        drop(tiles);
        color
    }

    #[test]
    fn one_light_shader_matches_the_general_one() {
        let s = lit_scene();
        let p = ShadeParams::new(&s, Encoding::Linear, [10, 20, 30, 40]);
        // A whole tile, and one cut by the image's right and bottom edges (29 × 21 of 32).
        for (w, h, seed) in [(32, 32, 1), (29, 21, 2), (64, 40, 3)] {
            let (r, g) = tile(32, seed);
            let one = shade(&p, &r, &g, w, h, true);
            let general = shade(&p, &r, &g, w, h, false);
            assert_eq!(one, general, "{w}x{h}");
            // Both wrote the tile: background where no triangle, lit pixels elsewhere.
            let tw = w.min(32) as usize;
            for y in 0..h.min(32) as usize {
                for x in 0..tw {
                    let px = one[y * w as usize + x];
                    let covered = r.vis_at(x, y) != NO_TRIANGLE;
                    assert_eq!(px == [10, 20, 30, 40], !covered, "pixel {x},{y}");
                }
            }
        }
    }

    #[test]
    fn binned_pairs_are_the_tiles_lights() {
        // The frame's pair count (FrameStats::light_tile_pairs) against the tiles' lists,
        // culled and not, and with no point light at all.
        let (mut scene, camera) = crate::scene::demo::demo_scene();
        let grid = crate::bins::grid::TileGrid::new(300, 200, 32);
        let mut fl = FrameLights::default();
        for (n, cull) in [(40, true), (40, false), (0, true)] {
            let b = scene.bounds.unwrap();
            scene.lights.points = crate::scene::demo::scatter_lights(&b, n, b.radius() * 0.1, 3);
            fl.prepare(&scene, &camera, &grid, cull);
            let sum: usize = (0..grid.count()).map(|t| fl.binned(t)).sum();
            assert_eq!(fl.pairs(), sum, "{n} lights, cull {cull}");
            assert_eq!(sum == 0, n == 0, "{n} lights, cull {cull}");
        }
    }

    #[test]
    fn grey_one_light_shader_matches_the_general_one() {
        // The spec's lighting and grey: one channel computed for three. Any channel of any of
        // the three colours off grey (by one bit) takes the three-channel loop.
        let mut s = Scene::new();
        s.lights = crate::scene::Lights::scene_spec();
        s.materials[0].diffuse = Vec3::splat(0.8);
        let p = ShadeParams::new(&s, Encoding::Linear, [10, 20, 30, 40]);
        assert!(OneLight::<f32x8>::of(&p, plain()).unwrap().grey);
        for (w, h, seed) in [(32, 32, 5), (29, 21, 6)] {
            let (r, g) = tile(32, seed);
            let one = shade(&p, &r, &g, w, h, true);
            assert_eq!(one, shade(&p, &r, &g, w, h, false), "{w}x{h}");
            let lit = one.iter().filter(|px| px[3] == 255).count();
            assert!(
                one.iter()
                    .any(|px| px[3] == 255 && px[0] > 40 && px[0] == px[1]),
                "{lit} lit pixels, none grey"
            );
        }
        let off = |v: Vec3| Vec3::new(v.x, f32::from_bits(v.y.to_bits() + 1), v.z);
        for k in 0..3 {
            let mut t = s.clone();
            match k {
                0 => t.lights.ambient = off(t.lights.ambient),
                1 => t.lights.directional[0].color = off(t.lights.directional[0].color),
                _ => t.materials[0].diffuse = off(t.materials[0].diffuse),
            }
            let p = ShadeParams::new(&t, Encoding::Linear, [0; 4]);
            assert!(
                !OneLight::<f32x8>::of(&p, plain()).unwrap().grey,
                "colour {k}"
            );
        }
    }

    #[test]
    fn one_light_colour_is_the_general_shaders_to_the_bit() {
        let s = lit_scene();
        let p = ShadeParams::new(&s, Encoding::Linear, [0; 4]);
        let one = OneLight::<f32x8>::of(&p, plain()).unwrap();
        let (_, g) = tile(32, 4);
        for i in (0..32 * 32).step_by(8) {
            let n = [0, 1, 2].map(|k| f32x8::new(g.normal[k][i..i + 8].try_into().unwrap()));
            let a = one.rgb(n).map(|c| c.to_array().map(f32::to_bits));
            let b = lit::<f32x8>(&s, n, None, None, false).map(|c| c.to_array().map(f32::to_bits));
            assert_eq!(a, b, "group {i}");
        }
    }

    #[test]
    fn one_light_shader_is_only_for_its_case() {
        let s = lit_scene();
        let lin = |s| ShadeParams::new(s, Encoding::Linear, [0; 4]);
        assert!(OneLight::<f32x8>::of(&lin(&s), plain()).is_some());
        let srgb = ShadeParams::new(&s, Encoding::Srgb, [0; 4]);
        assert!(OneLight::<f32x8>::of(&srgb, plain()).is_none());
        for layout in [
            GBufferLayout {
                albedo: true,
                ..plain()
            },
            GBufferLayout {
                material: true,
                ..plain()
            },
        ] {
            assert!(OneLight::<f32x8>::of(&lin(&s), layout).is_none());
        }
        let mut two = s.clone();
        two.lights.directional.push(two.lights.directional[0]);
        let mut none = s.clone();
        none.lights.directional.clear();
        let mut glowing = s.clone();
        glowing.materials[0].emissive = Vec3::splat(0.1);
        for other in [&two, &none, &glowing] {
            assert!(OneLight::<f32x8>::of(&lin(other), plain()).is_none());
        }
    }
}
