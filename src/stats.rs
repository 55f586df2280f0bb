//! What a frame did: [`FrameStats`], with the front end's counters ([`FrontStats`]) and the
//! time of each phase. Counters are summed over chunks and tiles in a fixed order, so they do
//! not depend on the thread count.

use std::time::Duration;

/// What one frame did, for benchmarks and diagnostics.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FrameStats {
    /// Front-end counters (culling, clipping, bin entries).
    pub front: FrontStats,
    /// Tiles in the grid.
    pub tiles: usize,
    /// Tile edge in pixels this frame used (see [`crate::RenderOptions::tile_size`]).
    pub tile_size: u32,
    /// Bytes per pixel of the largest g-buffer a tile of the frame filled, depth and visibility
    /// included (the layout's bytes per pixel); 8, depth and visibility alone, where no
    /// tile filled one (flat colours from the visibility buffer, the fused one-light pass,
    /// forward shading). The ray caster reports its layout's.
    pub gbuffer_bytes_per_pixel: usize,
    /// Point lights binned to tiles, summed over tiles.
    pub light_tile_pairs: u64,
    /// Time of the vertex phase.
    pub vertex_time: Duration,
    /// Time of clipping, set-up and binning.
    pub front_time: Duration,
    /// Time of light binning.
    pub light_time: Duration,
    /// Time of the tile phase (raster, g-buffer, shading, resolve).
    pub tile_time: Duration,
    /// CPU time of the transparent pass, summed over tiles and threads.
    pub transparent_cpu_time: Duration,
    /// Opaque triangles skipped in a tile before set-up because they lay wholly behind
    /// everything the tile held by then (summed over tiles and sample positions).
    pub depth_culled: u64,
}

/// Counters of what the front end did with the input (summed over chunks).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FrontStats {
    /// Input triangles.
    pub input: u64,
    /// Dropped for an out-of-range vertex index.
    pub invalid: u64,
    /// Dropped for NaN/Inf coordinates.
    pub nonfinite: u64,
    /// Entirely outside one clip plane.
    pub culled_outside: u64,
    /// Needed clipping.
    pub clipped: u64,
    /// Zero area after snapping.
    pub degenerate: u64,
    /// Back faces (with culling on).
    pub backface: u64,
    /// No pixel centre inside the bounding box.
    pub no_samples: u64,
    /// A box of at most 2 × 2 pixels whose centres the edges all miss (a triangle finer than
    /// the pixel grid): dropped, not binned. Counted only where the frame drops them (pixel
    /// centre sampling, not [`Renderer::partial_mask`](crate::Renderer::partial_mask), which
    /// looks at edges near samples).
    pub uncovered: u64,
    /// Set-up triangles produced (clipping may make several of one input).
    pub setup: u64,
    /// Bin entries (triangle × tile).
    pub bin_entries: u64,
}

impl std::ops::AddAssign for FrontStats {
    fn add_assign(&mut self, o: FrontStats) {
        self.input += o.input;
        self.invalid += o.invalid;
        self.nonfinite += o.nonfinite;
        self.culled_outside += o.culled_outside;
        self.clipped += o.clipped;
        self.degenerate += o.degenerate;
        self.backface += o.backface;
        self.no_samples += o.no_samples;
        self.uncovered += o.uncovered;
        self.setup += o.setup;
        self.bin_entries += o.bin_entries;
    }
}
