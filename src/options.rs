//! How to render: [`RenderOptions`] with every knob, the [`Shading`] path, and the automatic
//! tile size ([`auto_tile_size`]).

use crate::bins::grid::TileGrid;
use crate::camera::Camera;
use crate::error::{invalid, Result};
use crate::front::viewport::{DepthFormat, Viewport};
use crate::limits;
use crate::scene::texture::Encoding;
use crate::scene::Scene;

/// How to render. Every field has a default ([`RenderOptions::default`]); set the ones you need.
///
/// ```
/// use tegula::{DepthFormat, Encoding, Filter, RenderOptions, Renderer, Shading};
///
/// let opts = RenderOptions {
///     threads: 4,
///     samples: 4,                    // 4x MSAA
///     depth: DepthFormat::D32fRev,   // reversed-Z float depth
///     filter: Filter::Mip,           // trilinear textures
///     shading: Shading::Deferred,
///     encoding: Encoding::Srgb,
///     ..RenderOptions::default()
/// };
/// let renderer = Renderer::new(opts)?; // validates the options
/// assert_eq!(renderer.options().samples, 4);
/// # Ok::<(), tegula::Error>(())
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct RenderOptions {
    /// Threads that work on a frame; 0 = one per CPU. A frame runs on the thread that calls
    /// [`crate::Renderer::render`] and `threads − 1` of the renderer's pool threads (the pool has
    /// `threads`; the ray caster and the diagnostic passes use all of them).
    pub threads: usize,
    /// Tile edge in pixels, a multiple of 8 in 8..=128; `None` (the default) chooses per
    /// frame with [`auto_tile_size`]. Never changes the image.
    pub tile_size: Option<u32>,
    /// Drop triangles that are clockwise on screen (off by default).
    pub cull_back_faces: bool,
    /// How shaded colour becomes bytes.
    pub encoding: Encoding,
    /// Colour of pixels no triangle covers.
    pub background: [u8; 4],
    /// Deferred (g-buffer, then lights per pixel) or forward (lights per fragment as drawn).
    pub shading: Shading,
    /// Split a tile's light lists into depth slices where its depth range is wide (clustered
    /// shading). Changes speed only, never the image.
    pub cluster_lights: bool,
    /// Cull point lights per tile (screen rectangle, depth range). Off, every pixel loops over
    /// every light: the reference that shows culling never drops a light that reaches a pixel.
    pub cull_lights: bool,
    /// Fractional bits of snapped vertex coordinates, 4 to 8 (8, D3D11's rule, by default).
    /// Fewer bits move vertices by up to `2^-(bits+1)` px.
    pub subpixel_bits: u32,
    /// How depth is computed and stored (see [`DepthFormat`]); the target's depth plane holds
    /// the stored values, [`DepthFormat::to_view_depth`] turns them into distances.
    pub depth: DepthFormat,
    /// Samples per pixel: 1, or 4 for 4× multisampling on D3D's rotated grid. Every sample is
    /// rasterized, depth-tested, g-buffered and lit on its own, and the lit colours are averaged
    /// (in linear colour, with the background for uncovered samples) before encoding: normals
    /// are never averaged. The target's depth is the mean stored depth of the samples that were
    /// drawn (the clear value where none was; on a plane the four offsets cancel, so it is the
    /// centre's depth up to rounding); its alpha is
    /// `coverage · 255 + (1 − coverage) · background alpha`.
    pub samples: u32,
    /// How diffuse textures are filtered (bilinear by default; `Mip` for minified surfaces).
    pub filter: crate::scene::texture::Filter,
    /// Give the g-buffer every channel whatever the scene needs (off by default): only to
    /// measure what the scene-driven layout saves. Never changes the image.
    pub full_gbuffer: bool,
    /// Which instance of the tile kernels runs: the CPU's widest by default (AVX2 where it has
    /// it, chosen at run time), or `wide`'s compile-time baseline. Never changes the image.
    pub simd: crate::simd::Simd,
}

/// D3D's standard 4× pattern (rotated grid), in 1/16 pixel from the pixel centre.
pub const MSAA4_OFFSETS: [[i32; 2]; 4] = [[-2, -6], [6, -2], [-6, 2], [2, 6]];

/// How opaque surfaces are shaded (transparent ones are always shaded forward, after them).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Shading {
    /// Rasterize the tile into depth + visibility, fill the g-buffer once per pixel, then light
    /// every pixel once: O(fragments + pixels · lights).
    #[default]
    Deferred,
    /// Light every fragment that passes the depth test when it is drawn (the lecture's
    /// algorithm 1): O(fragments · lights). Same image as deferred.
    Forward,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            threads: 0,
            tile_size: None,
            cull_back_faces: false,
            encoding: Encoding::Linear,
            background: [0, 0, 0, 255],
            shading: Shading::Deferred,
            cluster_lights: true,
            cull_lights: true,
            subpixel_bits: limits::SUBPIXEL_BITS,
            depth: DepthFormat::D32f,
            samples: 1,
            filter: crate::scene::texture::Filter::Bilinear,
            full_gbuffer: false,
            simd: crate::simd::Simd::Auto,
        }
    }
}

/// The tile edge for a frame of `triangles` input triangles at `width x height` when
/// [`RenderOptions::tile_size`] is `None`, by the triangles per 32-pixel tile:
/// [`limits::SPARSE_TILE_SIZE`] (32) below 1.5, [`limits::MID_TILE_SIZE`] (48) from 1.5 to
/// below [`limits::SPARSE_TRIANGLES_PER_TILE`] (4), else [`limits::DEFAULT_TILE_SIZE`] (64).
///
/// With few triangles the set-up and binning cost little whatever the tile size, so smaller
/// tiles win: their buffers stay in the first-level cache and more of the background is
/// filled without being rasterized. With many, each triangle straddles more tiles and is set
/// up once per tile, so larger tiles win. In between, 48 pixels beat both. The thresholds are
/// measured crossovers (`docs/performance.md`, "Tile size"). The image is the same either way.
pub fn auto_tile_size(triangles: usize, width: u32, height: u32) -> u32 {
    let s = limits::SPARSE_TILE_SIZE;
    let tiles = width.div_ceil(s) as usize * height.div_ceil(s) as usize;
    if triangles.saturating_mul(10) < tiles.saturating_mul(limits::MID_TRIANGLE_TENTHS_PER_TILE) {
        s
    } else if triangles < tiles.saturating_mul(limits::SPARSE_TRIANGLES_PER_TILE) {
        limits::MID_TILE_SIZE
    } else {
        limits::DEFAULT_TILE_SIZE
    }
}

impl RenderOptions {
    /// The tile edge for a frame of `triangles` triangles at `width x height`: the fixed
    /// [`RenderOptions::tile_size`], or [`auto_tile_size`]'s choice.
    pub fn tile_for(&self, triangles: usize, width: u32, height: u32) -> u32 {
        self.tile_size
            .unwrap_or_else(|| auto_tile_size(triangles, width, height))
    }

    /// The tile grid of a frame of `scene` at `width x height`, tiles as [`Self::tile_for`].
    pub(crate) fn grid(&self, scene: &Scene, width: u32, height: u32) -> TileGrid {
        let tile = self.tile_for(scene.triangles.len(), width, height);
        TileGrid::new(width, height, tile)
    }

    /// Checks every field against its documented range.
    pub fn validate(&self) -> Result<()> {
        if let Some(t) = self.tile_size {
            if !(limits::MIN_TILE_SIZE..=limits::MAX_TILE_SIZE).contains(&t) || t % 8 != 0 {
                return Err(invalid!(
                    "tile size {t} is not supported: use a multiple of 8 from {} to {}",
                    limits::MIN_TILE_SIZE,
                    limits::MAX_TILE_SIZE
                ));
            }
        }
        if !(4..=limits::SUBPIXEL_BITS).contains(&self.subpixel_bits) {
            return Err(invalid!(
                "{} sub-pixel bits are not supported: use 4 to {}",
                self.subpixel_bits,
                limits::SUBPIXEL_BITS
            ));
        }
        if self.samples != 1 && self.samples != 4 {
            return Err(invalid!(
                "{} samples per pixel are not supported: use 1 or 4",
                self.samples
            ));
        }
        if self.threads > 1024 {
            return Err(invalid!(
                "{} threads is absurd (at most 1024)",
                self.threads
            ));
        }
        Ok(())
    }

    /// The viewport of a `w × h` frame through `camera` with these options.
    pub fn viewport(&self, w: u32, h: u32, camera: &Camera) -> Viewport {
        let vp = Viewport::with_subpixel_bits(w, h, self.subpixel_bits).with_depth(
            self.depth,
            camera.near,
            camera.far,
        );
        if self.samples > 1 {
            vp.with_sample_margin(6 * vp.one / 16)
        } else {
            vp
        }
    }

    /// The sample positions in sub-pixel units of `vp`: the first `n` of the array.
    pub(crate) fn sample_shifts(&self, vp: &Viewport) -> ([[i32; 2]; 4], usize) {
        if self.samples > 1 {
            (MSAA4_OFFSETS.map(|o| o.map(|v| v * vp.one / 16)), 4)
        } else {
            ([[0, 0]; 4], 1)
        }
    }
}
