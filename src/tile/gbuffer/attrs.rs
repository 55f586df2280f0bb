//! Per-triangle attribute data for the g-buffer fill: [`TriData`] (material, texture and the
//! interpolation planes of one triangle) and the small cache that keeps the last triangles'
//! data while a tile's pixels are filled row by row.

use glam::{Vec2, Vec3};

use crate::front::setup::{Plane, TriAttr};
use crate::scene::texture::{sample_bilinear, sample_mip, sample_nearest, Filter};
use crate::scene::{Normals, Scene};
use crate::tile::fetch::FrameTris;
use crate::tile::gbuffer::layout::{GBufferLayout, Sample};
use crate::tile::raster::NO_TRIANGLE;

/// What interpolation needs of one source triangle, gathered once per triangle rather than per
/// pixel (a tile's pixels come in runs of the same triangle).
#[derive(Clone, Copy, Debug)]
pub struct TriData<'a> {
    pub(crate) normals: [Vec3; 3],
    pub(crate) smooth: bool,
    uv: Option<([Vec2; 3], &'a crate::scene::texture::Texture)>,
    /// The layout's texture filter.
    filter: Filter,
    /// Texel-space uv edges `(tc1 − tc0, tc2 − tc0) · (width, height)`, for [`TriData::lod`]:
    /// `Some` only for a textured triangle under [`Filter::Mip`].
    lod_edges: Option<[Vec2; 2]>,
    diffuse: Vec3,
    pub(crate) material: u32,
}

/// Triangle `src`'s three corner normals, and whether they differ (a smooth triangle, whose
/// normal is interpolated).
#[inline(always)]
pub(crate) fn corner_normals(scene: &Scene, src: usize) -> ([Vec3; 3], bool) {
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
pub(crate) fn normal_planes_of(n: [Vec3; 3], a: &TriAttr) -> NormalPlanes {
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
    /// per pixel: three plane evaluations and the normalization.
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
            // The default filter inline, the others out of line, so the bilinear path pays one
            // predictable compare.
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
pub(crate) fn sample_filtered(
    filter: Filter,
    tex: &crate::scene::texture::Texture,
    uv: Vec2,
    lod: f32,
) -> glam::Vec4 {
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

/// The attribute set-ups of the triangles [`GBuffer::fill`] met in this tile, direct-mapped
/// by the low bits of the visibility id. A tile's row of pixels crosses several triangles and
/// the next row crosses them again, so a cache of the last one or two would set each one up
/// again on every row; a tile's triangles come in submission order, so their ids are mostly
/// consecutive and rarely share a slot.
pub(crate) struct AttrCache<'a> {
    /// The visibility id each slot holds ([`NO_TRIANGLE`]: none yet).
    ids: [u32; CACHE_SLOTS],
    /// Flat-shaded scenes: the one sample of each triangle. Kept apart from `attr`, so a
    /// miss writes 32 bytes rather than a whole set-up.
    flat: [Option<Sample>; CACHE_SLOTS],
    attr: [Option<(TriAttr, TriData<'a>, NormalPlanes)>; CACHE_SLOTS],
}

/// Slots of [`AttrCache`] (a power of two). Of 8 to 64, 32 ran best: with fewer, a big mesh's
/// triangles share slots; with more, a small scene pays more per tile to set the slots up.
pub(crate) const CACHE_SLOTS: usize = 32;

/// Slots of [`NormalCache`] (a power of two). More than [`CACHE_SLOTS`]: a slot is under a
/// third the size, and the worker keeps the cache, so a tile resets only the ids; on a big
/// mesh, where nearly every pixel shows a triangle of its own, more slots miss less. The
/// batches need more still: the ids noted for a batch claim their slots together, and with
/// too few slots their collisions send triangles back to the scalar set-up. 512 slots are
/// 32 KB of set-ups per worker.
pub(crate) const NORMAL_SLOTS: usize = 512;

/// Pixels per drawn triangle at most where [`NormalCache::batch_for`] chooses batches.
pub(crate) const BATCH_PIXELS: usize = 16;

/// Triangles [`normals_to`] queues for set-up before it shades the rows that show them.
pub(crate) const QUEUE_TARGET: usize = 24;

/// Fewest queued triangles set up together in lanes ([`NormalTri::set_up8`]); fewer are set up
/// one by one.
pub(crate) const SET_UP8_MIN: usize = 3;

/// What [`AttrCache::get`] found for a triangle.
pub(crate) enum Cached<'e, 'a> {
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
    pub(crate) fn get(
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
