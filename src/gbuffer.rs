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

use crate::binning::{FrameTris, TileRect};
use crate::raster::{TileRaster, NO_TRIANGLE};
use crate::scene::{Normals, Scene};
use crate::setup::{attr_planes8, Corners8, Plane, TriAttr};
use crate::shade::Sample;
use crate::simd::{F8, I8};
use crate::texture::{sample_bilinear, sample_mip, sample_nearest, Filter};
use glam::{Vec2, Vec3};

/// Which optional channels a frame's g-buffer has.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GBufferLayout {
    /// Per-pixel albedo (textured materials).
    pub albedo: bool,
    /// Per-pixel material index.
    pub material: bool,
    /// Per-pixel view depth (for positions: point lights, specular).
    pub view_depth: bool,
    /// How the albedo channel samples diffuse textures (the frame's
    /// [`crate::RenderOptions::filter`]).
    pub filter: Filter,
}

/// Bytes per pixel of the depth and visibility buffers, which every drawn tile has, g-buffer or
/// not.
pub const DEPTH_AND_VISIBILITY: usize = 4 + 4;

impl GBufferLayout {
    /// The smallest layout that renders `scene` exactly.
    pub fn for_scene(scene: &Scene) -> GBufferLayout {
        let textured =
            scene.texcoords.is_some() && scene.materials.iter().any(|m| m.diffuse_map.is_some());
        let specular = scene
            .materials
            .iter()
            .any(|m| m.specular.max_element() > 0.0);
        GBufferLayout {
            albedo: textured,
            material: !scene.triangle_materials.is_empty() && scene.materials.len() > 1,
            view_depth: !scene.lights.points.is_empty() || specular,
            filter: Filter::Bilinear,
        }
    }

    /// Every channel.
    pub fn full() -> GBufferLayout {
        GBufferLayout {
            albedo: true,
            material: true,
            view_depth: true,
            filter: Filter::Bilinear,
        }
    }

    /// Whether some channel needs the corner weights or the view depth per pixel (a texture,
    /// or positions); without one, a pixel's interpolation is its normal alone.
    pub fn needs_weights(&self) -> bool {
        self.albedo || self.view_depth
    }

    /// Bytes per pixel, depth and visibility included.
    pub fn bytes_per_pixel(&self) -> usize {
        DEPTH_AND_VISIBILITY
            + 12
            + 12 * self.albedo as usize
            + 2 * self.material as usize
            + 4 * self.view_depth as usize
    }
}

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

    /// Interpolates the visible triangle's attributes at every covered pixel of the tile.
    pub fn fill(
        &mut self,
        layout: GBufferLayout,
        rect: &TileRect,
        raster: &TileRaster,
        tris: &FrameTris<'_>,
        scene: &Scene,
    ) {
        self.fill_v::<wide::f32x8>(layout, rect, raster, tris, scene);
    }

    /// [`GBuffer::fill`] in the lanes `F` (the dispatcher's choice, see `simd.rs`).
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
        let gpr = s / crate::raster::LANES;
        let mut cache = AttrCache::default();
        let groups = (rect.w as usize).div_ceil(crate::raster::LANES);
        // Groups wholly on the image (the last may be cut by its right edge).
        let whole = rect.w as usize / crate::raster::LANES;
        for y in 0..rect.h as usize {
            let mut gx = 0;
            while gx < groups {
                let group = raster.vis[y * gpr + gx];
                let ids = group.to_array();
                let first = ids[0] as u32;
                // Eight pixels of one triangle (or none): skip, or one 8-wide pass. A fast path
                // the masked loop below would also cover, at 7% more instructions per frame.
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

/// Where [`normals_to`] hands a tile's unit normals: a shader that needs nothing per pixel but
/// the normal (one directional light, one material, no texture), which shades them as they
/// come, so they never pass through the g-buffer's planes.
pub(crate) trait NormalSink<F: F8> {
    /// Group `gx` of row `y`: no triangle.
    fn background(&mut self, y: usize, gx: usize);
    /// Groups `gx .. gx + run` of row `y`, every pixel of triangle `id`, whose normal is the
    /// same everywhere: `face` normalized ([`normalize_or_zero8`]; `face` in every lane).
    /// Left to the sink to normalize, so that one which keeps a colour per triangle does it
    /// once per triangle, not once per run.
    fn uniform(&mut self, y: usize, gx: usize, run: usize, id: u32, face: [F; 3]);
    /// Group `gx` of row `y`: normals `n` in the lanes of the mask `covered`, no triangle in
    /// the others.
    fn group(&mut self, y: usize, gx: usize, n: [F; 3], covered: F::I);
}

/// The normals [`GBuffer::fill`] would store for the tile's covered pixels, handed to `sink`
/// instead, where `layout` has no channel but the normal (no weights, albedo or material
/// ids). Each value is the one `fill` stores, by the same operations; a triangle whose normal
/// does not vary goes to [`NormalSink::uniform`] for its runs of whole groups, so a shader can
/// shade it once, not per pixel.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(crate) fn normals_to<F: F8>(
    layout: GBufferLayout,
    rect: &TileRect,
    raster: &TileRaster,
    tris: &FrameTris<'_>,
    scene: &Scene,
    cache: &mut NormalCache,
    sink: &mut impl NormalSink<F>,
) {
    debug_assert!(!layout.albedo && !layout.material);
    let s = raster.size();
    let gpr = s / crate::raster::LANES;
    // Every triangle's set-up, flat ones too (a flat triangle's `NormalTri` is not smooth):
    // the flat samples are `fill`'s shortcut for flat scenes, which the flat colours cover here.
    cache.reset();
    let groups = (rect.w as usize).div_ceil(crate::raster::LANES);
    let none = F::I::splat(NO_TRIANGLE as i32);
    let h = rect.h as usize;
    let mut y0 = 0;
    while y0 < h {
        // Rows up to a few batches' worth of triangles the cache lacks, set up together before
        // they are shaded (a big mesh's tile shows a new triangle every few pixels).
        let mut y1 = if cache.batch { y0 } else { h };
        while y1 < h && cache.queued.len() < QUEUE_TARGET {
            for g in &raster.vis[y1 * gpr..y1 * gpr + groups] {
                cache.note_group::<F>(F::I::from_wide(*g));
            }
            y1 += 1;
        }
        cache.set_up_queued::<F>(tris, scene);
        for y in y0..y1 {
            normals_row(y, rect, raster, tris, scene, cache, sink, none);
        }
        y0 = y1;
    }
}

/// [`normals_to`]'s row `y`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn normals_row<F: F8>(
    y: usize,
    rect: &TileRect,
    raster: &TileRaster,
    tris: &FrameTris<'_>,
    scene: &Scene,
    cache: &mut NormalCache,
    sink: &mut impl NormalSink<F>,
    none: F::I,
) {
    let gpr = raster.size() / crate::raster::LANES;
    let groups = (rect.w as usize).div_ceil(crate::raster::LANES);
    let whole = rect.w as usize / crate::raster::LANES;
    let py = rect.y0 + y as i32;
    let mut gx = 0;
    while gx < groups {
        let group = F::I::from_wide(raster.vis[y * gpr + gx]);
        let ids = group.to_array();
        let first = ids[0];
        let same = group.cmp_eq(F::I::splat(first)).all();
        if same && first == NO_TRIANGLE as i32 {
            sink.background(y, gx);
            gx += 1;
            continue;
        }
        let px0 = rect.x0 + (gx * 8) as i32;
        if same && gx < whole {
            let run = run_length::<F>(&raster.vis, y * gpr, gx, whole, first);
            if let Some(t) = cache.get(first as u32, tris, scene) {
                if t.smooth {
                    let lanes = NormalLanes::<F>::of(t, py);
                    // The columns stepped by 8, as `GBuffer::write_run` steps them.
                    let mut px = columns8::<F>(px0);
                    for g in 0..run {
                        let n = normalize_or_zero8(lanes.eval(px - lanes.x_ref));
                        sink.group(y, gx + g, n, F::I::splat(-1));
                        px = px + F::splat(8.0);
                    }
                } else {
                    let n = t.face;
                    let face = [F::splat(n.x), F::splat(n.y), F::splat(n.z)];
                    sink.uniform(y, gx, run, first as u32, face);
                }
            } else {
                // An id that names no triangle (never in a visibility buffer).
                for g in 0..run {
                    sink.background(y, gx + g);
                }
            }
            gx += run;
            continue;
        }
        // Several triangles (or some background, or the image's right edge): each
        // triangle's lanes computed 8 wide and merged before the normalization, which
        // works lane by lane, so one normalization serves all of the group's triangles.
        let covered = !group.cmp_eq(none);
        let on_image = (rect.w as usize - gx * 8).min(8);
        let mut todo = covered.move_mask() & ((1u32 << on_image) - 1);
        let zero = F::splat(0.0);
        let mut n = [zero; 3];
        while todo != 0 {
            let id = ids[todo.trailing_zeros() as usize];
            let lanes_of = group.cmp_eq(F::I::splat(id));
            todo &= !lanes_of.move_mask();
            let v = match cache.get(id as u32, tris, scene) {
                Some(t) => {
                    let lanes = NormalLanes::<F>::of(t, py);
                    lanes.unnormalized(lanes.fx(px0))
                }
                None => [zero; 3],
            };
            let m = lanes_of.to_bits();
            n = [
                m.blend(v[0], n[0]),
                m.blend(v[1], n[1]),
                m.blend(v[2], n[2]),
            ];
        }
        sink.group(y, gx, normalize_or_zero8(n), covered);
        gx += 1;
    }
}

/// How many groups of the row starting at `vis[row]`, from its group `gx` (which holds `id` in
/// every lane) up to before its group `whole`, hold `id` in every lane: a row's run of one
/// triangle.
#[inline(always)]
fn run_length<F: F8>(vis: &[wide::i32x8], row: usize, gx: usize, whole: usize, id: i32) -> usize {
    let mut run = 1;
    while gx + run < whole
        && F::I::from_wide(vis[row + gx + run])
            .cmp_eq(F::I::splat(id))
            .all()
    {
        run += 1;
    }
    run
}

/// What interpolation needs of one source triangle, gathered once per triangle rather than per
/// pixel (a tile's pixels come in runs of the same triangle).
#[derive(Clone, Copy, Debug)]
pub struct TriData<'a> {
    normals: [Vec3; 3],
    smooth: bool,
    uv: Option<([Vec2; 3], &'a crate::scene::Texture)>,
    /// The layout's texture filter.
    filter: Filter,
    /// Texel-space uv edges `(tc1 − tc0, tc2 − tc0) · (width, height)`, for [`TriData::lod`]:
    /// `Some` only for a textured triangle under [`Filter::Mip`].
    lod_edges: Option<[Vec2; 2]>,
    diffuse: Vec3,
    material: u32,
}

/// Triangle `src`'s three corner normals, and whether they differ (a smooth triangle, whose
/// normal is interpolated).
#[inline(always)]
fn corner_normals(scene: &Scene, src: usize) -> ([Vec3; 3], bool) {
    match &scene.normals {
        // Three bitwise-equal corner normals: the interpolated normal is that one scaled,
        // so the triangle takes the flat path (one normal, not interpolated per pixel),
        // which is also the exact value where interpolation would round.
        Normals::PerVertex(nv) => {
            let t = scene.triangles[src];
            let n = [nv[t[0] as usize], nv[t[1] as usize], nv[t[2] as usize]];
            let bits = |v: Vec3| v.to_array().map(f32::to_bits);
            (n, bits(n[0]) != bits(n[1]) || bits(n[1]) != bits(n[2]))
        }
        Normals::PerTriangle(nf) => ([nf[src]; 3], false),
    }
}

/// [`TriData::normal_planes`] of the corner normals `n`.
#[inline(always)]
fn normal_planes_of(n: [Vec3; 3], a: &TriAttr) -> NormalPlanes {
    let (d1, d2) = (n[1] - n[0], n[2] - n[0]);
    let f =
        |k: usize, g: fn(&Plane) -> f32| (n[0][k] * g(&a.w) + d1[k] * g(&a.b1)) + d2[k] * g(&a.b2);
    NormalPlanes(std::array::from_fn(|k| Plane {
        c: f(k, |p| p.c),
        dx: f(k, |p| p.dx),
        dy: f(k, |p| p.dy),
    }))
}

/// One triangle's [`TriData::normal_planes`]: x, y and z.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct NormalPlanes(pub [Plane; 3]);

impl<'a> TriData<'a> {
    /// Gathers triangle `src`'s corner data for `layout`.
    #[inline(always)]
    pub fn new(scene: &'a Scene, layout: GBufferLayout, src: usize) -> TriData<'a> {
        let t = scene.triangles[src];
        let [i0, i1, i2] = [t[0] as usize, t[1] as usize, t[2] as usize];
        let (normals, smooth) = corner_normals(scene, src);
        let m = scene.material_of(src);
        let mat = &scene.materials[m as usize];
        let uv = match (layout.albedo, mat.diffuse_map, scene.texcoords.as_ref()) {
            (true, Some(t), Some(tc)) => {
                Some(([tc[i0], tc[i1], tc[i2]], &scene.textures[t as usize]))
            }
            _ => None,
        };
        let lod_edges = match (layout.filter, &uv) {
            (Filter::Mip, Some((tc, tex))) => {
                let size = Vec2::new(tex.width as f32, tex.height as f32);
                Some([(tc[1] - tc[0]) * size, (tc[2] - tc[0]) * size])
            }
            _ => None,
        };
        TriData {
            normals,
            smooth,
            uv,
            filter: layout.filter,
            lod_edges,
            diffuse: mat.diffuse,
            material: if layout.material { m } else { 0 },
        }
    }

    /// [`TriData::new`] of set-up `a`'s source triangle, with its [`TriData::normal_planes`]
    /// under `a`: what [`TriData::sample_px`] needs of it.
    #[inline(always)]
    pub fn with_planes(
        scene: &'a Scene,
        layout: GBufferLayout,
        a: &TriAttr,
    ) -> (TriData<'a>, NormalPlanes) {
        let d = TriData::new(scene, layout, a.src as usize);
        let np = d.normal_planes(a);
        (d, np)
    }

    /// The surface attributes at weights `b` and view depth `w`, the normal as the weighted
    /// sum of the corners' (the ray caster's path, which has weights but no screen-space
    /// planes; the rasterizer's paths sample through [`TriData::sample_px`], whose normal
    /// agrees with this one up to rounding).
    #[inline]
    pub fn sample(&self, b: Vec3, w: f32) -> Sample {
        self.sample_lod(b, w, 0.0)
    }

    /// [`TriData::sample`] with the albedo at level of detail `lod` ([`TriData::albedo_lod`]).
    #[inline]
    pub fn sample_lod(&self, b: Vec3, w: f32, lod: f32) -> Sample {
        let n = self.normals;
        let normal = if self.smooth {
            (n[0] * b.x + n[1] * b.y + n[2] * b.z).normalize_or_zero()
        } else {
            n[0].normalize_or_zero()
        };
        Sample {
            normal,
            albedo: self.albedo_lod(b, lod),
            material: self.material,
            view_depth: w,
        }
    }

    /// The surface attributes at pixel `(px, py)` of the triangle's set-up `a`, whose
    /// [`TriData::normal_planes`] are `np`: the normal of [`TriData::normal_at`], and the
    /// albedo and view depth at the weights of [`TriAttr::weights`] (for a mip-mapped texture
    /// at the LOD of [`TriData::lod`]). The forward path samples through this and the 8-wide
    /// g-buffer fill (`GBuffer::write8`) computes the same values, so their images agree to
    /// the bit.
    #[inline]
    pub fn sample_px(&self, a: &TriAttr, np: &NormalPlanes, px: i32, py: i32) -> Sample {
        let (b, w) = a.weights(px, py);
        Sample {
            normal: self.normal_at(np, px as f32 - a.x_ref, py as f32 - a.y_ref),
            albedo: self.albedo_lod(b, self.lod(a, px, py)),
            material: self.material,
            view_depth: w,
        }
    }

    /// The planes of the triangle's interpolated normal, before normalization, under set-up
    /// `a`: `n0·q + (n1 − n0)·p1 + (n2 − n0)·p2`, coefficient by coefficient, with `q` the
    /// plane of `1/w` and `p1`, `p2` those of `β1/w`, `β2/w`.
    ///
    /// Why planes: the normal `Σ nᵢ·βᵢ` is that sum divided by `q`, and a positive scale does
    /// not change a direction, so the normal needs neither the division by `q` nor the weights
    /// per pixel: three plane evaluations and the normalization (frames of small smooth
    /// meshes ran 3-7% faster than with the weights: suzanne, cornell_box_sphere,
    /// transparency_d_tr, spider).
    #[inline]
    pub fn normal_planes(&self, a: &TriAttr) -> NormalPlanes {
        normal_planes_of(self.normals, a)
    }

    /// The unit normal (zero where degenerate) at offset `(fx, fy)` from the set-up's
    /// reference point: the normal planes `np` evaluated and normalized, or the face normal of
    /// a flat triangle.
    #[inline]
    pub fn normal_at(&self, np: &NormalPlanes, fx: f32, fy: f32) -> Vec3 {
        if self.smooth {
            let [x, y, z] = &np.0;
            Vec3::new(x.eval(fx, fy), y.eval(fx, fy), z.eval(fx, fy)).normalize_or_zero()
        } else {
            self.normals[0].normalize_or_zero()
        }
    }

    /// True when the albedo depends on a level of detail ([`TriData::lod`]): a textured
    /// triangle under [`Filter::Mip`].
    #[inline]
    pub fn needs_lod(&self) -> bool {
        self.lod_edges.is_some()
    }

    /// The texture's level of detail at pixel `(px, py)` of set-up `a`: `log2` of the longer of
    /// the screen-space derivatives `∂(u,v)/∂x`, `∂(u,v)/∂y` in texels of the full-size image
    /// (the isotropic GL/D3D rule). The derivatives are exact: uv is `(Σ tcᵢ·βᵢ/w) / (1/w)`, a
    /// quotient of planes, so `∂uv = (∂N − uv′·∂q) / q` with `q = 1/w`, `N = Σ eᵢ·βᵢ/w`. 0 when
    /// the triangle needs no LOD ([`TriData::needs_lod`]); may be negative (magnified) or
    /// non-finite (degenerate projection), which [`sample_mip`] treats as level 0 or the last
    /// level.
    #[inline]
    pub fn lod(&self, a: &TriAttr, px: i32, py: i32) -> f32 {
        let Some([e1, e2]) = self.lod_edges else {
            return 0.0;
        };
        let fx = px as f32 - a.x_ref;
        let fy = py as f32 - a.y_ref;
        let q = a.w.eval(fx, fy);
        let (p1, p2) = (a.b1.eval(fx, fy), a.b2.eval(fx, fy));
        // uv − tc0 in texels, and its derivatives.
        let rq = 1.0 / q;
        let uv = (e1 * p1 + e2 * p2) * rq;
        let ddx = (e1 * a.b1.dx + e2 * a.b2.dx - uv * a.w.dx) * rq;
        let ddy = (e1 * a.b1.dy + e2 * a.b2.dy - uv * a.w.dy) * rq;
        0.5 * ddx.length_squared().max(ddy.length_squared()).log2()
    }

    /// The albedo at weights `b`: `Kd`, times the diffuse texture where there is one, looked
    /// up with the layout's filter at LOD 0 (so [`Filter::Mip`] gives level 0 here).
    #[inline]
    pub fn albedo(&self, b: Vec3) -> Vec3 {
        self.albedo_lod(b, 0.0)
    }

    /// [`TriData::albedo`] at level of detail `lod` (used by [`Filter::Mip`] only; see
    /// [`TriData::lod`]).
    #[inline]
    pub fn albedo_lod(&self, b: Vec3, lod: f32) -> Vec3 {
        let mut albedo = self.diffuse;
        if let Some((tc, tex)) = &self.uv {
            let uv: Vec2 = tc[0] * b.x + tc[1] * b.y + tc[2] * b.z;
            // The default filter inline (the code the renderer had before filters), the others
            // out of line, so the bilinear path pays one predictable compare.
            let texel = if self.filter == Filter::Bilinear {
                sample_bilinear(tex, uv)
            } else {
                sample_filtered(self.filter, tex, uv, lod)
            };
            albedo *= Vec3::new(texel.x, texel.y, texel.z);
        }
        albedo
    }
}

/// A texture lookup with a filter other than the default bilinear one.
#[inline(never)]
fn sample_filtered(filter: Filter, tex: &crate::scene::Texture, uv: Vec2, lod: f32) -> glam::Vec4 {
    match filter {
        Filter::Nearest => sample_nearest(tex, uv),
        Filter::Bilinear => sample_bilinear(tex, uv),
        Filter::Mip => sample_mip(tex, uv, lod),
    }
}

/// [`TriData::sample`] of flat-shaded triangle `src` where the layout has no albedo channel
/// (what [`GBuffer::fill`] stores for every pixel of it), reading only its face normal and
/// material: not its corners, which only a texture would need. `None` for a scene with vertex
/// normals or a triangle it does not have.
#[inline(always)]
pub(crate) fn flat_sample(scene: &Scene, layout: GBufferLayout, src: usize) -> Option<Sample> {
    let Normals::PerTriangle(nf) = &scene.normals else {
        return None;
    };
    let m = scene.material_of(src);
    Some(Sample {
        normal: nf.get(src)?.normalize_or_zero(),
        albedo: scene.materials.get(m as usize)?.diffuse,
        material: if layout.material { m } else { 0 },
        view_depth: 0.0,
    })
}

/// [`TriData::sample`] of triangle `src` in one call.
#[inline]
pub fn sample_at(scene: &Scene, layout: GBufferLayout, src: usize, b: Vec3, w: f32) -> Sample {
    TriData::new(scene, layout, src).sample(b, w)
}

/// One triangle's interpolation constants on one row, splatted: [`TriLanes::at`] gives the
/// normals of [`TriData::normal_at`] and the weights and view depth of [`TriAttr::weights`] 8
/// pixels at a time, with their operations in their order, so every value equals the scalar
/// one (the forward path, which is scalar, must match the deferred one to the bit). Made once
/// for a run of groups of the same triangle, so the run's loop keeps them in registers.
struct TriLanes<F: F8> {
    /// The normal's constants.
    n: NormalLanes<F>,
    /// `(c, dx, dy · fy)` of the planes `w`, `b1`, `b2`.
    planes: [(F, F, F); 3],
}

impl<F: F8> TriLanes<F> {
    #[inline(always)]
    fn new(a: &TriAttr, d: &TriData<'_>, np: &NormalPlanes, py: i32) -> Self {
        let fy = py as f32 - a.y_ref;
        TriLanes {
            n: NormalLanes::new(a, d, np, py),
            planes: [
                row_plane(&a.w, fy),
                row_plane(&a.b1, fy),
                row_plane(&a.b2, fy),
            ],
        }
    }

    /// Unit normals (zero where degenerate), view depth `w` and the corner weights of pixels
    /// `px0 .. px0 + 8` of the row.
    #[inline(always)]
    fn at(&self, px0: i32) -> ([F; 3], F, [F; 3]) {
        let one = F::splat(1.0);
        let fx = self.n.fx(px0);
        let [pw, p1, p2] = self.planes;
        let w = one / eval(pw, fx);
        let b1 = eval(p1, fx) * w;
        let b2 = eval(p2, fx) * w;
        let b0 = (one - b1) - b2;
        (self.n.normal(fx), w, [b0, b1, b2])
    }
}

/// The part of [`TriLanes`] that a layout of normals alone needs: the normal planes (or the
/// face normal) of one row, splatted. Kept apart so that those paths splat none of the weight
/// planes (which LLVM hoisted above the branch that skipped them).
struct NormalLanes<F: F8> {
    x_ref: F,
    /// `(c, dx, dy · fy)` of the normal planes, x, y and z.
    planes: [(F, F, F); 3],
    /// The face normal (a flat triangle's, which is not interpolated).
    face: [F; 3],
    smooth: bool,
}

impl<F: F8> NormalLanes<F> {
    #[inline(always)]
    fn new(a: &TriAttr, d: &TriData<'_>, np: &NormalPlanes, py: i32) -> Self {
        Self::of(&NormalTri::new(a, d.normals[0], d.smooth, *np), py)
    }

    /// Row `py` of a triangle's normal: its [`NormalTri`].
    #[inline(always)]
    fn of(t: &NormalTri, py: i32) -> Self {
        let splat = F::splat;
        let fy = py as f32 - t.y_ref;
        let [nx, ny, nz] = &t.planes.0;
        let n0 = t.face;
        NormalLanes {
            x_ref: splat(t.x_ref),
            planes: [row_plane(nx, fy), row_plane(ny, fy), row_plane(nz, fy)],
            face: [splat(n0[0]), splat(n0[1]), splat(n0[2])],
            smooth: t.smooth,
        }
    }

    /// The offsets `px − x_ref` of pixels `px0 .. px0 + 8`.
    #[inline(always)]
    fn fx(&self, px0: i32) -> F {
        columns8::<F>(px0) - self.x_ref
    }

    /// The unit normals (zero where degenerate) at offsets `fx` on the row.
    #[inline(always)]
    fn normal(&self, fx: F) -> [F; 3] {
        normalize_or_zero8(self.unnormalized(fx))
    }

    /// [`NormalLanes::normal`] before its normalization.
    #[inline(always)]
    fn unnormalized(&self, fx: F) -> [F; 3] {
        if self.smooth {
            self.eval(fx)
        } else {
            self.face
        }
    }

    /// The normal planes at offsets `fx` on the row, before normalization.
    #[inline(always)]
    fn eval(&self, fx: F) -> [F; 3] {
        let [x, y, z] = self.planes;
        [eval(x, fx), eval(y, fx), eval(z, fx)]
    }
}

/// Plane `p` on the row `fy` from the set-up's reference: `(c, dx, dy · fy)`, splatted.
#[inline(always)]
fn row_plane<F: F8>(p: &Plane, fy: f32) -> (F, F, F) {
    (F::splat(p.c), F::splat(p.dx), F::splat(p.dy * fy))
}

/// The pixel columns `px0 .. px0 + 8` as floats.
#[inline(always)]
fn columns8<F: F8>(px0: i32) -> F {
    F::from_i32(F::I::splat(px0) + F::I::new([0, 1, 2, 3, 4, 5, 6, 7]))
}

/// A plane `(c, dx, dy · fy)` of one row at offsets `fx`: [`Plane::eval`]'s operations in its
/// order.
#[inline(always)]
fn eval<F: F8>((c, dx, dy): (F, F, F), fx: F) -> F {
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
fn lane_mask<F: F8>(bits: u32) -> F {
    let b = F::I::new([1, 2, 4, 8, 16, 32, 64, 128]);
    (F::I::splat(bits as i32) & b).cmp_eq(b).to_bits()
}

/// Stores `v` into `plane[i..i + 8]` in the lanes of `bits` (`mask` the same as a lane mask),
/// keeping the others.
#[inline(always)]
fn put8<F: F8>(plane: &mut [f32], i: usize, v: F, mask: F, bits: u32) {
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
fn put8x3<F: F8>(planes: &mut [Vec<f32>; 3], i: usize, v: [F; 3], mask: F, bits: u32) {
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
fn span8(plane: &mut [f32], i: usize) -> Option<&mut [f32; 8]> {
    plane.get_mut(i..i + 8)?.try_into().ok()
}

/// What a layout of normals alone needs of one triangle ([`normals_to`]): the reference
/// point, the normal planes, the face normal and whether it is smooth: 60 bytes against an
/// [`AttrCache`] slot's 200, which also keeps the weight planes, material and texture data
/// that the fused pass never reads, and gathers them on every miss (sphere_1m misses ~200 k
/// times per frame there: nearly each pixel shows a triangle of its own).
#[derive(Clone, Copy, Debug)]
struct NormalTri {
    /// The normal planes ([`TriData::normal_planes`]); unset (zero) where not `smooth`.
    planes: NormalPlanes,
    /// Corner 0's normal: the face normal where not `smooth`.
    face: Vec3,
    x_ref: f32,
    y_ref: f32,
    smooth: bool,
}

impl NormalTri {
    /// Triangle `id`'s set-up; `None` for an id that names no triangle. Out of line: scalar
    /// code, the same in every SIMD tier, that the tile loop calls once per triangle, so its
    /// registers do not crowd the loop's.
    #[inline(never)]
    fn set_up(id: u32, tris: &FrameTris<'_>, scene: &Scene) -> Option<NormalTri> {
        tris.attr(id).map(|a| {
            let (n, smooth) = corner_normals(scene, a.src as usize);
            let planes = if smooth {
                normal_planes_of(n, &a)
            } else {
                NormalPlanes::default()
            };
            NormalTri::new(&a, n[0], smooth, planes)
        })
    }

    /// [`NormalTri::set_up`] of the triangles `ids` (at most eight), handed to `put(lane,
    /// set-up)`: the same values, to the bit, set up together in lanes ([`attr_planes8`]) where
    /// the triangles have per-vertex normals and fit the lanes, one by one where not (stored
    /// triangles, large ones, flat normals). On sphere_1m a lane ran ~175 instructions
    /// against the scalar set-up's ~280: gathering into the lanes and storing out of them
    /// stays per triangle.
    #[inline(always)]
    fn set_up8<F: F8>(
        ids: &[u32],
        tris: &FrameTris<'_>,
        scene: &Scene,
        mut put: impl FnMut(usize, Option<NormalTri>),
    ) {
        let screen = &tris.verts.screen;
        // As long as the screen vertices, so that their bounds checks are the normals' too.
        let nv = match &scene.normals {
            Normals::PerVertex(nv) => nv.get(..screen.len()),
            Normals::PerTriangle(_) => None,
        };
        let Some(nv) = nv else {
            for (l, &id) in ids.iter().enumerate() {
                put(l, NormalTri::set_up(id, tris, scene));
            }
            return;
        };
        let mut corners = Corners8::default();
        let mut n = [[0f32; 8]; 9];
        let mut set = 0u32;
        for (l, &id) in ids.iter().enumerate().take(8) {
            // A stored triangle's id (`STORED` is the top bit, past any index) or a bad index
            // leaves its lane unset, for the scalar set-up.
            let Some(t) = scene.triangles.get(id as usize) else {
                continue;
            };
            let [i0, i1, i2] = t.map(|i| i as usize);
            if let (Some(a), Some(b), Some(c)) = (screen.get(i0), screen.get(i1), screen.get(i2)) {
                let (na, nb, nc) = (nv[i0], nv[i1], nv[i2]);
                corners.set(0, l, a);
                corners.set(1, l, b);
                corners.set(2, l, c);
                for (k, v) in [na, nb, nc].iter().enumerate() {
                    n[3 * k][l] = v.x;
                    n[3 * k + 1][l] = v.y;
                    n[3 * k + 2][l] = v.z;
                }
                set |= 1 << l;
            }
        }
        let p = attr_planes8::<F>(&corners, set, &tris.vp);
        // Loops, not `array::from_fn` or `fold`: their closures stayed calls, compiled without
        // the caller's target features, and so were the lane operations inside them.
        let mut flat = F::I::splat(-1);
        let mut planes = [[[0f32; 8]; 3]; 3];
        for k in 0..3 {
            let (n0, n1, n2) = (F::new(n[k]), F::new(n[3 + k]), F::new(n[6 + k]));
            // `corner_normals`' test: a corner normal that differs from another in any bit.
            flat = flat & n0.to_bits().cmp_eq(n1.to_bits()) & n1.to_bits().cmp_eq(n2.to_bits());
            // `normal_planes_of` in lanes: the same operations in the same order.
            let (d1, d2) = (n1 - n0, n2 - n0);
            for (j, out) in planes[k].iter_mut().enumerate() {
                *out = ((n0 * p.w[j] + d1 * p.b1[j]) + d2 * p.b2[j]).to_array();
            }
        }
        let smooth = !flat.move_mask();
        let (x_ref, y_ref) = (p.x_ref.to_array(), p.y_ref.to_array());
        for (l, &id) in ids.iter().enumerate().take(8) {
            if p.live >> l & 1 == 0 {
                put(l, NormalTri::set_up(id, tris, scene));
                continue;
            }
            let smooth = smooth >> l & 1 != 0;
            // Indexed in place: `planes.map` copied the whole array for each lane.
            let p = &planes;
            let plane = |k: usize| Plane {
                c: p[k][0][l],
                dx: p[k][1][l],
                dy: p[k][2][l],
            };
            let planes = if smooth {
                NormalPlanes([plane(0), plane(1), plane(2)])
            } else {
                NormalPlanes::default()
            };
            let (x_ref, y_ref) = tris.shift_ref(x_ref[l], y_ref[l]);
            put(
                l,
                Some(NormalTri {
                    planes,
                    face: Vec3::new(n[0][l], n[1][l], n[2][l]),
                    x_ref,
                    y_ref,
                    smooth,
                }),
            );
        }
    }

    #[inline(always)]
    fn new(a: &TriAttr, face: Vec3, smooth: bool, planes: NormalPlanes) -> NormalTri {
        NormalTri {
            x_ref: a.x_ref,
            y_ref: a.y_ref,
            planes,
            face,
            smooth,
        }
    }
}

/// [`AttrCache`] for [`normals_to`]: the [`NormalTri`] of the triangles met last, direct
/// mapped on the visibility id. A tile worker keeps one, so a tile resets only its ids.
#[derive(Debug)]
pub(crate) struct NormalCache {
    /// The visibility id each slot holds ([`NO_TRIANGLE`]: none yet).
    ids: Box<[u32; NORMAL_SLOTS]>,
    tris: Box<[Option<NormalTri>; NORMAL_SLOTS]>,
    /// Ids whose slots [`NormalCache::note`] claimed, to be set up together.
    queued: Vec<u32>,
    /// Whether [`normals_to`] sets the tile's triangles up in batches ahead of shading
    /// ([`NormalCache::batch_for`]) rather than one by one as it meets them.
    batch: bool,
}

impl Default for NormalCache {
    fn default() -> Self {
        NormalCache {
            ids: Box::new([NO_TRIANGLE; NORMAL_SLOTS]),
            tris: Box::new([None; NORMAL_SLOTS]),
            queued: Vec::new(),
            batch: false,
        }
    }
}

impl NormalCache {
    /// Forgets every slot (the ids name triangles of one frame and sample position).
    #[inline(always)]
    fn reset(&mut self) {
        self.ids.fill(NO_TRIANGLE);
    }

    /// Chooses how the next tile's triangles are set up, from how many the tile drew in the
    /// pixels of `rect`: in batches where it drew one triangle per [`BATCH_PIXELS`] pixels or
    /// more, one by one otherwise. The scan that notes the ids costs a few instructions per
    /// group of eight pixels, which tiles of larger triangles do not win back (batched
    /// everywhere, cornell_box_sphere ran 25.6 M instructions per frame against 23.2).
    #[inline(always)]
    pub(crate) fn batch_for(&mut self, drawn: usize, rect: &TileRect) {
        let pixels = rect.w.max(0) as usize * rect.h.max(0) as usize;
        self.batch = drawn.saturating_mul(BATCH_PIXELS) >= pixels;
    }

    /// Claims `id`'s slot where it holds another triangle, queueing `id` for
    /// [`NormalCache::set_up_queued`]. Two ids queued for one slot leave it to the later one,
    /// whose set-up is also stored later: each slot's set-up is always that of its id, and
    /// [`NormalCache::get`] sets up again what such a collision evicted.
    #[inline(always)]
    fn note(&mut self, id: u32) {
        let k = id as usize & (NORMAL_SLOTS - 1);
        if id != NO_TRIANGLE && self.ids[k] != id {
            self.ids[k] = id;
            self.queued.push(id);
        }
    }

    /// [`NormalCache::note`] of each triangle the group of ids `group` shows.
    #[inline(always)]
    fn note_group<F: F8>(&mut self, group: F::I) {
        let ids = group.to_array();
        let first = ids[0];
        if group.cmp_eq(F::I::splat(first)).all() {
            self.note(first as u32);
            return;
        }
        let mut todo = 0xffu32;
        while todo != 0 {
            let id = ids[todo.trailing_zeros() as usize];
            todo &= !group.cmp_eq(F::I::splat(id)).move_mask();
            self.note(id as u32);
        }
    }

    /// Sets up the queued ids into their slots, eight at a time ([`NormalTri::set_up8`]).
    #[inline(always)]
    fn set_up_queued<F: F8>(&mut self, tris: &FrameTris<'_>, scene: &Scene) {
        let slots = &mut self.tris;
        for batch in self.queued.chunks(8) {
            let mut put = |l: usize, t: Option<NormalTri>| {
                slots[batch[l] as usize & (NORMAL_SLOTS - 1)] = t;
            };
            if batch.len() >= SET_UP8_MIN {
                NormalTri::set_up8::<F>(batch, tris, scene, put);
            } else {
                for (l, &id) in batch.iter().enumerate() {
                    put(l, NormalTri::set_up(id, tris, scene));
                }
            }
        }
        self.queued.clear();
    }

    /// Triangle `id`'s [`NormalTri`], set up on a miss; `None` for an id that names no
    /// triangle. The values are [`AttrCache::get`]'s (the same planes by the same operations).
    #[inline(always)]
    fn get(&mut self, id: u32, tris: &FrameTris<'_>, scene: &Scene) -> Option<&NormalTri> {
        let k = id as usize & (NORMAL_SLOTS - 1);
        if self.ids[k] != id {
            self.ids[k] = id;
            self.tris[k] = NormalTri::set_up(id, tris, scene);
        }
        self.tris[k].as_ref()
    }
}

/// The attribute set-ups of the triangles [`GBuffer::fill`] met in this tile, direct-mapped
/// by the low bits of the visibility id. A tile's row of pixels crosses several triangles and
/// the next row crosses them again, so a cache of the last one or two would set each one up
/// again on every row; a tile's triangles come in submission order, so their ids are mostly
/// consecutive and rarely share a slot.
struct AttrCache<'a> {
    /// The visibility id each slot holds ([`NO_TRIANGLE`]: none yet).
    ids: [u32; CACHE_SLOTS],
    /// Flat-shaded scenes: the one sample of each triangle. Kept apart from `attr`, so a
    /// miss writes 32 bytes rather than a whole set-up.
    flat: [Option<Sample>; CACHE_SLOTS],
    attr: [Option<(TriAttr, TriData<'a>, NormalPlanes)>; CACHE_SLOTS],
}

/// Slots of [`AttrCache`] (a power of two). 32 measured best of 8 to 64: fewer share slots
/// on big meshes, more cost their set-up per tile on small scenes.
const CACHE_SLOTS: usize = 32;

/// Slots of [`NormalCache`] (a power of two). More than [`CACHE_SLOTS`]: a slot is under a
/// third the size, and the worker keeps the cache, so a tile resets only the ids (sphere_1m
/// missed 209 k times per frame at 128 slots, 256 k at 32, 196 k at 4096, set up one by one).
/// The batches need more: the ids noted for a batch claim their slots together, and at 128
/// slots their collisions cost sphere_1m 56 k scalar set-ups a frame. 512 slots (32 KB of
/// set-ups per worker) ran sphere_1m in 426.3 M instructions per frame and sphere_100k in
/// 112.1, 256 slots in 428.0 and 115.0 (more than at 128 one by one: 113.6).
const NORMAL_SLOTS: usize = 512;

/// Pixels per drawn triangle at most where [`NormalCache::batch_for`] chooses batches.
const BATCH_PIXELS: usize = 16;

/// Triangles [`normals_to`] queues for set-up before it shades the rows that show them.
const QUEUE_TARGET: usize = 24;

/// Fewest queued triangles set up together in lanes ([`NormalTri::set_up8`]); fewer are set up
/// one by one.
const SET_UP8_MIN: usize = 3;

/// What [`AttrCache::get`] found for a triangle.
enum Cached<'e, 'a> {
    /// The sample every pixel of a flat-shaded triangle gets.
    Flat(&'e Sample),
    /// The attribute set-up, corner data and normal planes to interpolate.
    Attr(&'e TriAttr, &'e TriData<'a>, &'e NormalPlanes),
    /// An id that names no triangle.
    None,
}

impl Default for AttrCache<'_> {
    fn default() -> Self {
        AttrCache {
            ids: [NO_TRIANGLE; CACHE_SLOTS],
            flat: [None; CACHE_SLOTS],
            attr: std::array::from_fn(|_| None),
        }
    }
}

impl<'a> AttrCache<'a> {
    /// The cached data of triangle `id`, set up on a miss: the flat sample where `flat` (no
    /// weights, so no attribute set-up), else the attribute set-up.
    #[inline(always)]
    fn get(
        &mut self,
        id: u32,
        tris: &FrameTris<'_>,
        scene: &'a Scene,
        layout: GBufferLayout,
        flat: bool,
    ) -> Cached<'_, 'a> {
        let k = id as usize & (CACHE_SLOTS - 1);
        if self.ids[k] != id {
            self.ids[k] = id;
            if flat {
                self.flat[k] = tris
                    .source(id)
                    .and_then(|src| flat_sample(scene, layout, src as usize));
            } else {
                self.attr[k] = tris.attr(id).map(|a| {
                    let (d, np) = TriData::with_planes(scene, layout, &a);
                    (a, d, np)
                });
            }
        }
        match (flat, &self.flat[k], &self.attr[k]) {
            (true, Some(s), _) => Cached::Flat(s),
            (false, _, Some((a, d, np))) => Cached::Attr(a, d, np),
            _ => Cached::None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{Lights, Material, SceneBuilder};
    use crate::setup::Plane;

    #[test]
    fn normal_setups_in_lanes_equal_the_scalar_ones_to_the_bit() {
        let mut next = crate::xorshift64(0x853c_49e6_748f_ea9bu64);
        let vp = crate::vertex::Viewport::new(640, 360);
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
            screen.push(crate::vertex::ScreenVertex {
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
        let verts = crate::vertex::Vertices {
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
                        0 => crate::binning::STORED | 3,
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
        let t = b.texture(crate::demo::checker(size, 4, [255; 3], [0; 3]));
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
