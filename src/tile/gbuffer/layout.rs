//! Which g-buffer channels a frame needs ([`GBufferLayout`], chosen from the scene), and one
//! pixel's interpolated attributes ([`Sample`]), the unit the shaders read.

use glam::Vec3;

use crate::scene::texture::Filter;
use crate::scene::Scene;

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

/// What the shader needs of one surface point: a g-buffer texel, or a fragment in the forward
/// path.
#[derive(Clone, Copy, Debug)]
pub struct Sample {
    /// Unit normal, world space (zero if degenerate).
    pub normal: Vec3,
    /// Linear albedo.
    pub albedo: Vec3,
    /// Material index.
    pub material: u32,
    /// View depth `w` (only meaningful when positions are needed).
    pub view_depth: f32,
}
