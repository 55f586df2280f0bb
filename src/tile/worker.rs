//! What a tile worker owns and reads: [`TileWorker`], the per-thread buffers reused from tile to
//! tile (depth and visibility, g-buffer, colour, light lists, depth bound), and [`TileCtx`], the
//! frame's read-only inputs to every tile.

use crate::bins::grid::TileGrid;
use crate::options::{RenderOptions, Shading};
use crate::scene::Scene;
use crate::simd::Level;
use crate::tile::depth_bound::DepthBound;
use crate::tile::fetch::FrameTris;
use crate::tile::gbuffer::layout::GBufferLayout;
use crate::tile::gbuffer::normals::NormalCache;
use crate::tile::gbuffer::GBuffer;
use crate::tile::raster::TileRaster;
use crate::tile::shade::flat::{flat_direct, FlatColors};
use crate::tile::shade::lights::{FrameLights, TileLights};
use crate::tile::shade::{ShadeParams, TileColor};

/// Per-worker scratch of the tile phase.
pub(crate) struct TileWorker {
    pub(crate) raster: TileRaster,
    pub(crate) gbuf: GBuffer,
    /// Linear colour, coverage 1 where something was drawn.
    pub(crate) color: TileColor,
    pub(crate) lights: TileLights,
    pub(crate) transparent: Vec<(f32, u32, u32)>,
    /// Multisampling: the sum of the samples' colours, of their stored depths where drawn,
    /// and how many were drawn.
    pub(crate) accum: TileColor,
    pub(crate) depth_sum: Vec<f32>,
    pub(crate) depth_n: Vec<f32>,
    /// The tile's depth bounds (kept here, not set up per tile: its block array is 1 KB).
    pub(crate) bound: DepthBound,
    /// The fused one-light pass's per-triangle set-up ([`OneLight::fill_and_shade`]).
    pub(crate) normals: NormalCache,
}

impl TileWorker {
    /// Sizes and clears the multisample accumulators.
    pub(crate) fn prepare_accum(&mut self, size: usize) {
        if self.accum.planes[0].len() != size * size {
            self.accum = TileColor::new(size);
        }
        self.accum.clear();
        for d in [&mut self.depth_sum, &mut self.depth_n] {
            d.clear();
            d.resize(size * size, 0.0);
        }
    }

    pub(crate) fn new(size: usize) -> TileWorker {
        TileWorker {
            raster: TileRaster::new(size),
            gbuf: GBuffer::new(size),
            color: TileColor::new(size),
            lights: TileLights::default(),
            transparent: Vec::new(),
            accum: TileColor::default(),
            depth_sum: Vec::new(),
            depth_n: Vec::new(),
            bound: DepthBound::default(),
            normals: NormalCache::default(),
        }
    }
}

/// What every tile of a frame shares.
#[derive(Clone, Copy)]
pub(crate) struct TileCtx<'a> {
    pub(crate) grid: TileGrid,
    pub(crate) tris: &'a FrameTris<'a>,
    pub(crate) scene: &'a Scene,
    pub(crate) layout: GBufferLayout,
    pub(crate) params: ShadeParams<'a>,
    /// Where [`flat_direct`] holds for the frame: the flat tiles' colours.
    pub(crate) flat: Option<FlatColors<'a>>,
    /// No point light and no specular material: a tile with nothing transparent shades each
    /// normal as it interpolates it, where [`OneLight`] applies (no texture, no material ids,
    /// one directional light, linear encoding).
    pub(crate) fuse: bool,
    pub(crate) lights: &'a FrameLights,
    pub(crate) shading: Shading,
    pub(crate) cluster: bool,
    /// Sample positions (sub-pixel units); one `[0, 0]` without multisampling.
    pub(crate) shifts: &'a [[i32; 2]],
    /// Stored value of the depth clear.
    pub(crate) far: f32,
    /// Counters summed over the frame's tiles.
    pub(crate) counters: &'a TileCounters,
    /// The instance of the tile kernels to run (what the CPU has and the options allow).
    pub(crate) level: Level,
}

/// What the tile workers count for [`FrameStats`], summed over tiles.
#[derive(Default)]
pub(crate) struct TileCounters {
    /// Nanoseconds spent in the transparent pass.
    pub(crate) transparent_ns: std::sync::atomic::AtomicU64,
    /// Opaque bin entries skipped before set-up, wholly behind their tile's depth bound.
    pub(crate) depth_culled: std::sync::atomic::AtomicU64,
    /// The largest [`GBufferLayout::bytes_per_pixel`] a tile filled (0: none did).
    pub(crate) gbuffer_bytes: std::sync::atomic::AtomicUsize,
}

impl<'a> TileCtx<'a> {
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn new(
        grid: TileGrid,
        tris: &'a FrameTris<'a>,
        layout: GBufferLayout,
        opts: &RenderOptions,
        params: ShadeParams<'a>,
        lights: &'a FrameLights,
        shading: Shading,
        shifts: &'a [[i32; 2]],
        counters: &'a TileCounters,
    ) -> TileCtx<'a> {
        TileCtx {
            grid,
            tris,
            scene: tris.scene,
            layout,
            params,
            flat: flat_direct(&params, lights, layout).then(|| FlatColors::new(params, layout)),
            fuse: !lights.has_points() && params.specular_free,
            lights,
            shading,
            cluster: opts.cluster_lights,
            shifts,
            far: tris.vp.depth.clear_value(),
            counters,
            level: opts.simd.level(),
        }
    }

    /// This context with the triangles of one sample position.
    pub(crate) fn with_tris<'b>(&'b self, tris: &'b FrameTris<'b>) -> TileCtx<'b> {
        TileCtx { tris, ..*self }
    }
}
