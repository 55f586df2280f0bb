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
//! triangle only, however much overdraw the tile had.

use crate::binning::{ChunkBins, TileRect};
use crate::limits::CHUNK_LOCAL_BITS;
use crate::raster::{TileRaster, NO_TRIANGLE};
use crate::scene::{Normals, Scene};
use crate::shade::Sample;
use crate::texture::sample_bilinear;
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
}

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
        }
    }

    /// Every channel.
    pub fn full() -> GBufferLayout {
        GBufferLayout {
            albedo: true,
            material: true,
            view_depth: true,
        }
    }

    /// Bytes per pixel, depth and visibility included.
    pub fn bytes_per_pixel(&self) -> usize {
        4 + 4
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
    /// Unit normal, world space (zero where no triangle or a degenerate normal).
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
        chunks: &[ChunkBins],
        scene: &Scene,
    ) {
        self.prepare(layout);
        let s = self.size;
        let local_mask = (1u32 << CHUNK_LOCAL_BITS) - 1;
        // Flat normals and no channel that varies across a triangle: every pixel of a triangle
        // gets the same values, so neighbours that share the triangle reuse them.
        let flat = matches!(scene.normals, Normals::PerTriangle(_))
            && !layout.albedo
            && !layout.view_depth;
        let gpr = s / crate::raster::LANES;
        let mut last = NO_TRIANGLE;
        let mut cached: Option<Sample> = None;
        for y in 0..rect.h as usize {
            for gx in 0..(rect.w as usize).div_ceil(crate::raster::LANES) {
                let ids = raster.vis[y * gpr + gx].to_array();
                for (l, &id) in ids.iter().enumerate() {
                    let x = gx * crate::raster::LANES + l;
                    let id = id as u32;
                    if id == NO_TRIANGLE || x >= rect.w as usize {
                        continue;
                    }
                    let chunk = &chunks[(id >> CHUNK_LOCAL_BITS) as usize];
                    let attr = &chunk.attrs[(id & local_mask) as usize];
                    let i = y * s + x;
                    if flat {
                        if id != last || cached.is_none() {
                            cached =
                                Some(sample_at(scene, layout, attr.src as usize, Vec3::ZERO, 0.0));
                            last = id;
                        }
                        if let Some(c) = cached {
                            self.store(i, &c);
                        }
                    } else {
                        let (b, w) = attr.weights(rect.x0 + x as i32, rect.y0 + y as i32);
                        self.write(i, scene, attr.src as usize, b, w);
                    }
                }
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
    #[inline]
    pub fn write(&mut self, i: usize, scene: &Scene, src: usize, b: Vec3, w: f32) {
        let s = sample_at(scene, self.layout, src, b, w);
        self.store(i, &s);
    }
}

/// The surface attributes of triangle `src` at weights `b` and view depth `w`, computed the way
/// the g-buffer stores them: the one place where attributes are interpolated, for the deferred
/// and forward paths, the rasterizer and the ray caster alike.
#[inline]
pub fn sample_at(scene: &Scene, layout: GBufferLayout, src: usize, b: Vec3, w: f32) -> Sample {
    let [i0, i1, i2] = scene.triangles[src].map(|v| v as usize);
    let normal = match &scene.normals {
        Normals::PerVertex(nv) => (nv[i0] * b.x + nv[i1] * b.y + nv[i2] * b.z).normalize_or_zero(),
        Normals::PerTriangle(nf) => nf[src].normalize_or_zero(),
    };
    let m = scene.material_of(src);
    let mat = &scene.materials[m as usize];
    let mut albedo = mat.diffuse;
    if layout.albedo {
        if let (Some(t), Some(tc)) = (mat.diffuse_map, scene.texcoords.as_ref()) {
            let uv: Vec2 = tc[i0] * b.x + tc[i1] * b.y + tc[i2] * b.z;
            let texel = sample_bilinear(&scene.textures[t as usize], uv);
            albedo *= Vec3::new(texel.x, texel.y, texel.z);
        }
    }
    Sample {
        normal,
        albedo,
        material: if layout.material { m } else { 0 },
        view_depth: w,
    }
}
