//! Every numeric limit of the pipeline, with the arithmetic that fixes it.
//!
//! The rasterizer works in fixed point with [`SUBPIXEL_BITS`] fractional bits. Coordinates are
//! taken relative to the centre of the target, so the representable range is symmetric. Per
//! tile, the edge functions are stepped in whole pixels with 32-bit integers; the bounds below
//! are chosen so that this never overflows (see `src/tile/raster.rs` for the proof of the step
//! bound).

/// Fractional bits of the snapped vertex coordinates (D3D11 requires exactly 8).
pub const SUBPIXEL_BITS: u32 = 8;
/// One pixel in sub-pixel units.
pub const SUBPIXEL_ONE: i32 = 1 << SUBPIXEL_BITS;

/// Half-width of the guard band in pixels, measured from the target's centre.
///
/// Snapped coordinates stay within `±GUARD_BAND_PX * 256 = ±2^21` sub-pixel units, so an edge's
/// delta is below `2^22` and its per-pixel step fits comfortably in 32 bits: over a tile of
/// [`MAX_TILE_SIZE`] pixels an edge function changes by less than `2 * 2^22 * 128 = 2^30`.
/// Geometry beyond the band is clipped in homogeneous space; inside it, no x/y clipping happens.
pub const GUARD_BAND_PX: i32 = 1 << 13;

/// The clip planes sit this many pixels inside the guard band, so a vertex produced by clipping
/// (exact only up to float rounding) always snaps inside the representable range.
pub const GUARD_BAND_MARGIN_PX: f32 = 4.0;

/// Largest supported target width or height. The guard band must contain the whole target.
pub const MAX_TARGET_DIM: u32 = GUARD_BAND_PX as u32;

/// Smallest supported tile edge in pixels (one SIMD block).
pub const MIN_TILE_SIZE: u32 = 8;
/// Largest supported tile edge in pixels (bounds the 32-bit edge stepping, see above).
pub const MAX_TILE_SIZE: u32 = 128;
/// Tile edge in pixels that the automatic choice ([`crate::RenderOptions::tile_size`] `None`)
/// takes for scenes with many triangles per tile, where a larger tile repeats fewer set-ups of
/// the triangles that straddle tiles (the sweeps: `docs/performance.md`, "Tile size").
pub const DEFAULT_TILE_SIZE: u32 = 64;
/// Tile edge the automatic choice takes for sparse scenes: its tile's buffers stay in the
/// first-level cache, and more of the background goes through the plain fill.
pub const SPARSE_TILE_SIZE: u32 = 32;
/// Below this many triangles per [`SPARSE_TILE_SIZE`] tile of the target the automatic choice
/// takes a smaller tile than [`DEFAULT_TILE_SIZE`] (a measured crossover: `docs/performance.md`,
/// "Tile size").
pub const SPARSE_TRIANGLES_PER_TILE: usize = 4;
/// Tile edge the automatic choice takes between the sparse and the dense scenes.
pub const MID_TILE_SIZE: u32 = 48;
/// From this many tenths of a triangle per [`SPARSE_TILE_SIZE`] tile (1.5) up to
/// [`SPARSE_TRIANGLES_PER_TILE`], the automatic choice takes [`MID_TILE_SIZE`] (a measured
/// crossover: `docs/performance.md`, "Tile size").
pub const MID_TRIANGLE_TENTHS_PER_TILE: usize = 15;

/// A triangle clipped against the six planes (near, far, four guard-band sides) is a convex
/// polygon of at most 3 + 6 = 9 vertices, which becomes a fan of at most 7 triangles.
pub const MAX_CLIPPED_VERTICES: usize = 9;
/// See [`MAX_CLIPPED_VERTICES`].
pub const MAX_CLIPPED_TRIANGLES: usize = MAX_CLIPPED_VERTICES - 2;

/// Triangles are set up and binned in chunks; the visibility id of a triangle stored in its
/// chunk is `1` (tag bit), the chunk (these bits), then its index in the chunk.
pub const CHUNK_BITS: u32 = 8;
/// Bits left for the stored triangle's index within a chunk.
pub const CHUNK_LOCAL_BITS: u32 = 31 - CHUNK_BITS;
/// Most chunks per frame.
pub const MAX_CHUNKS: usize = 1 << CHUNK_BITS;
/// Most input triangles per chunk: every one may become [`MAX_CLIPPED_TRIANGLES`] set-up ones,
/// and all of them must have a local index below `2^CHUNK_LOCAL_BITS - 1` (the last value marks
/// "no triangle").
pub const MAX_CHUNK_INPUT: usize = ((1usize << CHUNK_LOCAL_BITS) - 2) / MAX_CLIPPED_TRIANGLES;
/// Most triangles one frame accepts (about 306 million; source triangle indices must also
/// stay below the tag bit, 2^31).
pub const MAX_TRIANGLES: usize = MAX_CHUNKS * MAX_CHUNK_INPUT;

/// Most vertices one scene may hold (vertex indices are `u32`).
pub const MAX_VERTICES: usize = u32::MAX as usize;

/// Largest texture edge accepted from an image file.
pub const MAX_TEXTURE_DIM: u32 = 16384;

/// Most point lights in one scene.
pub const MAX_POINT_LIGHTS: usize = 1 << 20;

/// Largest OBJ file read (the whole file is read into memory; 4 GiB).
pub const MAX_OBJ_BYTES: u64 = 4 << 30;
/// Largest MTL file read.
pub const MAX_MTL_BYTES: u64 = 256 << 20;
/// Largest texture image file read.
pub const MAX_IMAGE_FILE_BYTES: u64 = 1 << 30;
