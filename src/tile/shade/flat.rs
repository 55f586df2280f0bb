//! The fused passes, where shading needs no g-buffer: a flat-shaded frame's colour per
//! triangle (computed once, in the front end) written straight from the visibility buffer, and
//! the one-directional-light pass that shades normals as they are interpolated, eight pixels at
//! a time.

use glam::Vec3;

use crate::bins::grid::TileRect;
use crate::scene::texture::{encode8, encode8_grey, encode8_linear, pixels8, Encoding};
use crate::scene::{Normals, Scene};
use crate::simd::{F8, I8};
use crate::tile::fetch::FrameTris;
use crate::tile::gbuffer::lanes::normalize_or_zero8;
use crate::tile::gbuffer::layout::GBufferLayout;
use crate::tile::gbuffer::normals::{normals_to, NormalCache, NormalSink};
use crate::tile::gbuffer::GBuffer;
use crate::tile::raster::{TileRaster, NO_TRIANGLE};
use crate::tile::shade::lanes::{group8, lit, splat3};
use crate::tile::shade::lights::{FrameLights, TileLights};
use crate::tile::shade::{directional_groups, put_pixels, ShadeParams, TargetSink};
use crate::tile::window::TileWindow;

/// Whether every tile that [`flat_direct`] lets shade through [`FlatColors`] will, whatever
/// light culling keeps: `flat_direct` with no point light in the scene at all. The front end
/// then computes the colours of the triangles it bins by reference, eight per shader call.
pub(crate) fn flat_frame(p: &ShadeParams<'_>, layout: GBufferLayout) -> bool {
    flat_unlit(p, layout) && p.scene.lights.points.is_empty()
}

/// Flat normals, no per-pixel albedo (no texture) and no specular material: each triangle has
/// one colour wherever the directional lights alone light it.
pub(crate) fn flat_unlit(p: &ShadeParams<'_>, layout: GBufferLayout) -> bool {
    matches!(p.scene.normals, Normals::PerTriangle(_)) && !layout.albedo && p.specular_free
}

/// Whether [`FlatColors`] may shade a frame's tiles: flat normals, no per-pixel
/// albedo (no texture), no point light and no specular material, so [`directional_groups`]
/// would give every pixel of a triangle the same colour.
pub(crate) fn flat_direct(
    p: &ShadeParams<'_>,
    lights: &FrameLights,
    layout: GBufferLayout,
) -> bool {
    flat_unlit(p, layout) && !lights.has_points()
}

/// The encoded colours of a frame's flat-shaded triangles where [`flat_direct`] holds: what
/// the rasterizer writes into a tile's visibility buffer in place of their ids, so that the
/// tile's resolve is a copy ([`flat_values_to_target`]).
#[derive(Clone, Copy)]
pub(crate) struct FlatColors<'a> {
    p: ShadeParams<'a>,
    layout: GBufferLayout,
}

impl<'a> FlatColors<'a> {
    /// The colours of the frame shaded with `p` and `layout`.
    pub fn new(p: ShadeParams<'a>, layout: GBufferLayout) -> Self {
        FlatColors { p, layout }
    }

    /// The background, encoded as the visibility buffer holds it.
    pub fn background(&self) -> u32 {
        u32::from_le_bytes(self.p.background)
    }

    /// The encoded colour of triangle `id` (the background for an id that names none): the
    /// 8-wide shader's ([`lit`] and [`encode8`] on its splatted sample), so the bytes are those
    /// of the g-buffer fill followed by [`shade_tile_to_target`]. A method, not a closure: a
    /// closure left out of line would lose the AVX2 target feature.
    ///
    /// Entries binned by reference take the colour the front end left in their chunk `chunk`
    /// ([`FlatColors::of_sources8`]), where it did.
    #[inline(always)]
    pub fn get<F: F8>(&self, chunk: usize, id: u32, tris: &FrameTris<'_>) -> u32 {
        if id & crate::bins::chunk::STORED == 0 {
            if let Some(c) = tris.chunks.get(chunk).and_then(|ch| ch.color(id)) {
                return c;
            }
        }
        match tris.source(id) {
            Some(src) => self.of_source::<F>(src as usize),
            None => self.background(),
        }
    }

    /// The encoded colour of source triangle `src` (the background for one the scene lacks).
    #[inline(always)]
    pub fn of_source<F: F8>(&self, src: usize) -> u32 {
        let (p, layout) = (self.p, self.layout);
        u32::from_le_bytes(
            match crate::tile::gbuffer::attrs::flat_sample(p.scene, layout, src) {
                Some(s) => {
                    let mats = layout.material.then_some([s.material as u16; 8]);
                    let n = splat3::<F>(s.normal);
                    let rgb = lit::<F>(p.scene, n, None, mats, p.emissive);
                    encode8(p.encoding, rgb, F::I::splat(-1), p.background)[0]
                }
                None => p.background,
            },
        )
    }

    /// [`FlatColors::of_source`] of eight source triangles, one per lane of one shader call:
    /// the front end's batch of eight. The shader and encoder work lane by lane, so each
    /// colour is the one [`FlatColors::of_source`] gives.
    #[inline(always)]
    pub fn of_sources8<F: F8>(&self, src: [usize; 8]) -> [u32; 8] {
        let (p, layout) = (self.p, self.layout);
        let scene = p.scene;
        let mut normal = [[0.0f32; 8]; 3];
        let mut mats = [0u16; 8];
        // `flat_sample`'s normal and material, without the rest of its sample.
        let mut whole = true;
        match &scene.normals {
            Normals::PerTriangle(nf) => {
                for (l, &s) in src.iter().enumerate() {
                    let m = scene.material_of(s);
                    match nf.get(s) {
                        Some(n) if (m as usize) < scene.materials.len() => {
                            normal[0][l] = n.x;
                            normal[1][l] = n.y;
                            normal[2][l] = n.z;
                            mats[l] = m as u16;
                        }
                        _ => whole = false,
                    }
                }
            }
            Normals::PerVertex(_) => whole = false,
        }
        if !whole {
            // A triangle or material the scene lacks: one at a time, as the tiles would.
            let mut out = [0; 8];
            for (o, &s) in out.iter_mut().zip(&src) {
                *o = self.of_source::<F>(s);
            }
            return out;
        }
        let n = normalize_or_zero8([F::new(normal[0]), F::new(normal[1]), F::new(normal[2])]);
        let rgb = lit::<F>(
            p.scene,
            n,
            None,
            layout.material.then_some(mats),
            p.emissive,
        );
        encode8(p.encoding, rgb, F::I::splat(-1), p.background).map(u32::from_le_bytes)
    }
}

/// A tile drawn with [`FlatColors`] values in its visibility buffer (cleared to
/// [`FlatColors::background`]), copied into its target rows: every pixel's colour is already
/// there.
#[inline(always)]
pub(crate) fn flat_values_to_target(
    rect: &TileRect,
    raster: &TileRaster,
    rows: &mut TileWindow<'_, [u8; 4]>,
) {
    let gpr = raster.size() / crate::simd::LANES;
    for (y, row) in rows.rows().enumerate().take(rect.h as usize) {
        for gx in 0..(rect.w as usize).div_ceil(8) {
            let px = raster.vis[y * gpr + gx]
                .to_array()
                .map(|v| (v as u32).to_le_bytes());
            put_pixels(row, gx, px);
        }
    }
}

/// [`shade_tile`] straight into the tile's target rows, encoded: no colour planes in between.
/// Only for tiles lit by the ambient term and directional lights alone with no specular
/// material (the 8-wide shader); returns false, writing nothing, for any other tile. The bytes
/// are those of [`shade_tile`] followed by the resolve.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(crate) fn shade_tile_to_target<F: F8>(
    p: &ShadeParams<'_>,
    tl: &TileLights,
    rect: &TileRect,
    raster: &TileRaster,
    g: &GBuffer,
    size: usize,
    rows: &mut TileWindow<'_, [u8; 4]>,
) -> bool {
    if tl.total() != 0 || !p.specular_free {
        return false;
    }
    if let Some(one) = OneLight::<F>::of(p, g.layout) {
        one.groups(rect, raster, g, size, rows);
        return true;
    }
    let mut sink = TargetSink {
        rows,
        enc: p.encoding,
        bg: p.background,
    };
    directional_groups::<F>(p, rect, raster, g, size, &mut sink);
    true
}

/// The common case of [`shade_tile_to_target`]: one directional light, no albedo or material
/// channel (every pixel takes material 0's diffuse colour), no emission, linear encoding.
/// Its constants are splatted once per tile and none of the general shader's per-group
/// choices remain; the operations are [`lit`]'s and [`encode8`]'s, in their order, so the
/// bytes are the same (`one_light_shader_matches_the_general_one`).
pub(crate) struct OneLight<F: F8> {
    ambient: [F; 3],
    dir: [F; 3],
    color: [F; 3],
    diffuse: [F; 3],
    bg: [u8; 4],
    /// Ambient, light and material colours each grey (three bitwise-equal channels, as under
    /// the spec's lighting): the three channels are the same operations on the same values,
    /// so one is computed and encoded, and stored in all three.
    pub(crate) grey: bool,
}

impl<F: F8> OneLight<F> {
    /// The constants, where the tile's scene and layout are this case.
    #[inline(always)]
    pub(crate) fn of(p: &ShadeParams<'_>, layout: GBufferLayout) -> Option<Self> {
        let scene = p.scene;
        let [light] = scene.lights.directional.as_slice() else {
            return None;
        };
        let plain =
            !layout.albedo && !layout.material && p.encoding == Encoding::Linear && !p.emissive;
        // `if`, not `bool::then`: its closure is compiled out of line, without AVX2.
        if !plain {
            return None;
        }
        let diffuse = scene.materials.first().map_or(Vec3::ZERO, |m| m.diffuse);
        let grey = |v: Vec3| v.x.to_bits() == v.y.to_bits() && v.y.to_bits() == v.z.to_bits();
        Some(OneLight {
            ambient: splat3::<F>(scene.lights.ambient),
            dir: splat3::<F>(light.direction),
            color: splat3::<F>(light.color),
            diffuse: splat3::<F>(diffuse),
            bg: p.background,
            grey: grey(scene.lights.ambient) && grey(light.color) && grey(diffuse),
        })
    }

    /// [`lit`]'s colour of normals `n` with one light and material 0's diffuse colour.
    /// Written out, not `array::from_fn`: its closure is compiled out of line, without AVX2.
    #[inline(always)]
    pub(crate) fn rgb(&self, n: [F; 3]) -> [F; 3] {
        let (a, c, m) = (self.ambient, self.color, self.diffuse);
        let ndl = self.n_dot_l(n);
        [
            m[0] * (a[0] + c[0] * ndl),
            m[1] * (a[1] + c[1] * ndl),
            m[2] * (a[2] + c[2] * ndl),
        ]
    }

    /// [`OneLight::rgb`]'s red channel alone: every channel, where the colours are grey.
    #[inline(always)]
    fn red(&self, n: [F; 3]) -> F {
        self.diffuse[0] * (self.ambient[0] + self.color[0] * self.n_dot_l(n))
    }

    /// The encoded colour of normals `n` in the lanes of `covered`, the background elsewhere;
    /// one channel computed for all three where `GREY`.
    #[inline(always)]
    fn encode<const GREY: bool>(&self, n: [F; 3], covered: F::I) -> F::I {
        if GREY {
            encode8_grey::<F>(self.red(n), covered, self.bg)
        } else {
            encode8_linear::<F>(self.rgb(n), covered, self.bg)
        }
    }

    /// `max(0, n · l)`, as [`lit`] computes it.
    #[inline(always)]
    fn n_dot_l(&self, n: [F; 3]) -> F {
        let d = self.dir;
        F::splat(0.0).max(n[0] * d[0] + n[1] * d[1] + n[2] * d[2])
    }

    /// Interpolates the tile's normals ([`normals_to`]) and shades and encodes them into its
    /// target rows, with no g-buffer: the bytes of [`GBuffer::fill`] then
    /// [`OneLight::groups`].
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn fill_and_shade(
        &self,
        layout: GBufferLayout,
        rect: &TileRect,
        raster: &TileRaster,
        tris: &FrameTris<'_>,
        scene: &Scene,
        cache: &mut NormalCache,
        rows: &mut TileWindow<'_, [u8; 4]>,
    ) {
        if self.grey {
            let mut sink = OneLightSink::<F, true> {
                one: self,
                rows,
                colours: [(NO_TRIANGLE, [0; 4]); COLOUR_SLOTS],
            };
            normals_to::<F>(layout, rect, raster, tris, scene, cache, &mut sink);
        } else {
            let mut sink = OneLightSink::<F, false> {
                one: self,
                rows,
                colours: [(NO_TRIANGLE, [0; 4]); COLOUR_SLOTS],
            };
            normals_to::<F>(layout, rect, raster, tris, scene, cache, &mut sink);
        }
    }

    /// Shades and encodes the tile's groups into its target rows.
    #[inline(always)]
    pub(crate) fn groups(
        &self,
        rect: &TileRect,
        raster: &TileRaster,
        g: &GBuffer,
        size: usize,
        rows: &mut TileWindow<'_, [u8; 4]>,
    ) {
        // A loop for each, so neither has the choice in it.
        if self.grey {
            self.groups_in::<true>(rect, raster, g, size, rows)
        } else {
            self.groups_in::<false>(rect, raster, g, size, rows)
        }
    }

    /// [`OneLight::groups`], with one channel computed for all three where `GREY`.
    #[inline(always)]
    fn groups_in<const GREY: bool>(
        &self,
        rect: &TileRect,
        raster: &TileRaster,
        g: &GBuffer,
        size: usize,
        rows: &mut TileWindow<'_, [u8; 4]>,
    ) {
        let gpr = size / crate::simd::LANES;
        let groups = (rect.w as usize).div_ceil(8);
        let n = &g.normal;
        for (y, row) in rows.rows().enumerate().take(rect.h as usize) {
            let at = y * size;
            let (Some(nx), Some(ny), Some(nz), Some(vis)) = (
                n[0].get(at..at + size),
                n[1].get(at..at + size),
                n[2].get(at..at + size),
                raster.vis.get(y * gpr..y * gpr + groups),
            ) else {
                continue;
            };
            for (gx, &vis) in vis.iter().enumerate() {
                let vis = F::I::from_wide(vis);
                let empty = vis.cmp_eq(F::I::splat(NO_TRIANGLE as i32));
                // Lanes, not pixel arrays, on both sides: arrays merged through the stack.
                let px = if empty.all() {
                    F::I::splat(u32::from_le_bytes(self.bg) as i32)
                } else {
                    let i = gx * 8;
                    let n = [group8::<F>(nx, i), group8::<F>(ny, i), group8::<F>(nz, i)];
                    self.encode::<GREY>(n, !empty)
                };
                put_pixels(row, gx, pixels8(px));
            }
        }
    }
}

/// [`OneLight`] shading the normals of [`normals_to`] into a tile's target rows as they come:
/// [`OneLight::groups`]'s colours and bytes, without the g-buffer's normal planes between the
/// fill and the shader, and one colour per tile for a triangle whose normal does not vary.
pub(crate) struct OneLightSink<'s, 'r, 'w, F: F8, const GREY: bool> {
    one: &'s OneLight<F>,
    rows: &'r mut TileWindow<'w, [u8; 4]>,
    /// The encoded colours of the tile's uniform triangles, direct-mapped by the low bits of
    /// their ids, as the g-buffer's attribute cache maps them: `(id, colour)`, with
    /// [`NO_TRIANGLE`] in a slot not yet filled.
    colours: [(u32, [u8; 4]); COLOUR_SLOTS],
}

/// Slots of [`OneLightSink::colours`] (a power of two): as many as the attribute cache has.
pub(crate) const COLOUR_SLOTS: usize = 32;

impl<F: F8, const GREY: bool> NormalSink<F> for OneLightSink<'_, '_, '_, F, GREY> {
    #[inline(always)]
    fn background(&mut self, y: usize, gx: usize) {
        let bg = self.one.bg;
        put_pixels(self.rows.row(y), gx, [bg; 8]);
    }

    #[inline(always)]
    fn uniform(&mut self, y: usize, gx: usize, run: usize, id: u32, face: [F; 3]) {
        let k = id as usize & (COLOUR_SLOTS - 1);
        if self.colours[k].0 != id {
            // Every lane the same normal, so every lane the same colour: encoded once per
            // triangle (until another one takes its slot).
            let n = normalize_or_zero8(face);
            let c =
                (self.one.encode::<GREY>(n, F::I::splat(-1)).to_array()[0] as u32).to_le_bytes();
            self.colours[k] = (id, c);
        }
        let px = self.colours[k].1;
        if let Some(dst) = self.rows.row(y).get_mut(gx * 8..(gx + run) * 8) {
            dst.fill(px);
        }
    }

    #[inline(always)]
    fn group(&mut self, y: usize, gx: usize, n: [F; 3], covered: F::I) {
        let px = pixels8(self.one.encode::<GREY>(n, covered));
        put_pixels(self.rows.row(y), gx, px);
    }
}
