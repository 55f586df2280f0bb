//! The renderer: runs the stages in order over a frame and owns every buffer they reuse.
//!
//! ```text
//! Scene ──vertex──▶ Vertices ──clip+setup (per chunk, parallel)──▶ ChunkBins
//!       ──per tile (parallel): raster ▶ TileRaster ▶ gbuffer ▶ GBuffer ▶ shade ▶ colour ▶ resolve──▶ Target
//! ```
//!
//! Output never depends on the thread count or the tile size: every per-pixel value is a function
//! of the pixel's position and the triangles binned to it, visited in submission order.

use crate::binning::{
    stored_id, ChunkBins, FrameTris, FrontStats, TileGrid, TileRect, TriRef, STORED,
};
use crate::camera::Camera;
use crate::clip::{clip_triangle, Polygon};
use crate::error::{invalid, Error, Result};
use crate::gbuffer::{GBuffer, GBufferLayout, NormalCache, DEPTH_AND_VISIBILITY};
use crate::gbuffer::{NormalPlanes, TriData};
use crate::limits;
use crate::raster::{
    count_coverage, mark_partial, AlphaTest, DepthBound, NothingHidden, Occlusion, TileRaster,
    LANES,
};
use crate::raycast::Bvh;
use crate::scene::Scene;
use crate::setup::{
    classify, classify8, classify_binned, covers_a_centre, raster_setup, setup_stored,
    source_corners, Corners8, Rejected, SetupVertex, TriSetup, Verdicts8, FLAG_ALPHA_TEST,
    FLAG_TRANSPARENT,
};
use crate::shade::{
    flat_direct, flat_frame, flat_values_to_target, shade_sample, shade_tile, shade_tile_to_target,
    tile_depth_range, FlatColors, FrameLights, OneLight, ShadeParams, TileColor, TileLights,
};
use crate::simd::{Level, F8};
use crate::target::{split_target, Framebuffer, Target, TileQueue, TileTarget, TileWindow};
use crate::texture::{encode_linear8, sample_bilinear, Encoding};
use crate::vertex::{clip_of, transform64, DepthFormat, Vertices, Viewport, OUT_NONFINITE};
use rayon::prelude::*;
use std::time::{Duration, Instant};

/// How to render.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderOptions {
    /// Threads that work on a frame; 0 = one per CPU. A frame runs on the thread that calls
    /// [`Renderer::render`] and `threads − 1` of the renderer's pool threads (the pool has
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
    pub filter: crate::texture::Filter,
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
            filter: crate::texture::Filter::Bilinear,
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
/// filled without being rasterized (transparency_d_tr at 1080p, 2 threads, 1.01 -> 0.77 ms).
/// With many, each triangle straddles more tiles and is set up once per tile
/// (stanford_bunny 5.53 -> 5.99 ms at 32). In between, 48 pixels beat both (teapot, spot and
/// generated meshes of 3,000 to 7,000 triangles, see README). The image is the same either
/// way.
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
    fn grid(&self, scene: &Scene, width: u32, height: u32) -> TileGrid {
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
    fn sample_shifts(&self, vp: &Viewport) -> ([[i32; 2]; 4], usize) {
        if self.samples > 1 {
            (MSAA4_OFFSETS.map(|o| o.map(|v| v * vp.one / 16)), 4)
        } else {
            ([[0, 0]; 4], 1)
        }
    }
}

/// What one frame did, for benchmarks and diagnostics.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FrameStats {
    /// Front-end counters (culling, clipping, bin entries).
    pub front: FrontStats,
    /// Tiles in the grid.
    pub tiles: usize,
    /// Tile edge in pixels this frame used (see [`RenderOptions::tile_size`]).
    pub tile_size: u32,
    /// Bytes per pixel of the largest g-buffer a tile of the frame filled, depth and visibility
    /// included ([`GBufferLayout::bytes_per_pixel`]); 8, depth and visibility alone, where no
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

/// Renders scenes; keeps its thread pool and buffers across frames.
pub struct Renderer {
    opts: RenderOptions,
    pool: std::sync::Arc<rayon::ThreadPool>,
    verts: Vertices,
    chunks: Vec<ChunkBins>,
    lights: FrameLights,
    workers: Workers,
    /// The stages' per-thread runs of their items ([`TileQueue`], `team_items`), one per pool
    /// thread.
    shares: Vec<crate::target::Share>,
    /// Per-material set-up flags of the current frame (kept for its allocation).
    mat_flags: Vec<u32>,
    /// [`FrontParams::batch`]: off only in a test, to compare.
    batch_front: bool,
}

/// The threads of one frame's stages (vertices, front end, tiles): the calling thread
/// (member 0) and up to `threads − 1` of the pool's threads (members 1 ..). Each member takes
/// the stage's work from shared counters until none is left (`target::take_share`), so a
/// helper that starts late only finds less to do, and the calling thread never waits for the
/// pool to start.
///
/// Why not `pool.install` and rayon's own joins: on this project's host (a 2-vCPU VM) a pool
/// thread that had gone to sleep took 30–60 µs to wake, and each frame had up to three such
/// waits on its critical path (the frame handed to the pool, the front end's join, the frame
/// handed back): suzanne 0.87, spider 0.92, cornell_box_sphere 0.93, cube 0.93 of the time
/// without them (2 threads, medians of 11 paired ratios), sphere_1m 1.01, living_room 0.97.
struct Team<'p> {
    pool: &'p rayon::ThreadPool,
    helpers: usize,
}

/// How long the calling thread spins, at most, for helpers still inside their last piece of
/// work before it lets rayon's scope wait for them (which may sleep).
const TEAM_SPIN: Duration = Duration::from_micros(500);

impl<'p> Team<'p> {
    fn of(pool: &'p rayon::ThreadPool) -> Team<'p> {
        Team {
            pool,
            helpers: pool.current_num_threads().saturating_sub(1),
        }
    }

    /// Runs `work(member)` on the calling thread and on up to `max_helpers` pool threads, and
    /// returns when all have. `work` must take its share from a common source until it runs
    /// out, and must not itself run rayon work (a member is not always a pool thread).
    fn run(&self, max_helpers: usize, work: &(dyn Fn(usize) + Sync)) {
        use std::sync::atomic::{AtomicUsize, Ordering};
        let helpers = self.helpers.min(max_helpers);
        if helpers == 0 {
            work(0);
            return;
        }
        let started = AtomicUsize::new(0);
        let finished = AtomicUsize::new(0);
        self.pool.in_place_scope(|s| {
            for member in 1..=helpers {
                let (started, finished) = (&started, &finished);
                s.spawn(move |_| {
                    started.fetch_add(1, Ordering::AcqRel);
                    work(member);
                    finished.fetch_add(1, Ordering::Release);
                });
            }
            work(0);
            // A helper still inside its last piece ends it soon: wait for it spinning, not
            // asleep. One that has not started finds nothing left; the scope waits for it.
            let t = Instant::now();
            let mut k = 0u32;
            while finished.load(Ordering::Acquire) < started.load(Ordering::Acquire) {
                std::hint::spin_loop();
                k = k.wrapping_add(1);
                if k % 64 == 0 && t.elapsed() > TEAM_SPIN {
                    break;
                }
            }
        });
    }
}

/// Runs `f(i, item)` once for each of `items` (the first [`limits::MAX_CHUNKS`] of them), on
/// the team of `pool`: each member takes its own consecutive items first, then what is left of
/// the others' (`target::take_share`).
fn team_items<T: Send>(
    pool: &rayon::ThreadPool,
    shares: &mut [crate::target::Share],
    items: impl Iterator<Item = T>,
    f: &(dyn Fn(usize, T) + Sync),
) {
    let mut cells: [std::sync::Mutex<Option<T>>; limits::MAX_CHUNKS] =
        std::array::from_fn(|_| std::sync::Mutex::new(None));
    let mut n = 0;
    for (cell, item) in cells.iter_mut().zip(items) {
        *cell.get_mut().unwrap_or_else(|e| e.into_inner()) = Some(item);
        n += 1;
    }
    crate::target::share_out(shares, n);
    let shares = &*shares;
    Team::of(pool).run(n.saturating_sub(1), &|member| {
        while let Some(r) = crate::target::take_share(shares, member, 1) {
            for i in r {
                let item = cells
                    .get(i)
                    .and_then(|c| c.lock().unwrap_or_else(|e| e.into_inner()).take());
                if let Some(item) = item {
                    f(i, item);
                }
            }
        }
    });
}

/// How many tiles a member of the tile phase's team takes from the queue at once: a 64-pixel
/// tile's worth of pixels. Each take is an atomic read-modify-write, a full fence that waits for
/// the last tiles' stores to the target to drain, so tiny tiles are taken several at a time
/// (see [`Workers`] for what a fence per tile cost).
fn tiles_per_job(tile: u32) -> usize {
    (4096 / (tile as usize * tile as usize)).max(1)
}

/// The tile phase's scratch, one per member of the team ([`Team`]), kept across frames so a
/// steady stream of frames allocates none. A member holds its own slot's lock for the whole
/// tile phase, so the lock is never contended nor re-entered.
///
/// Not locked per tile: the unlock is a full fence that waits for the tile's stores to the
/// target to drain, where they could otherwise overlap the next tile's work (`perf` put 15% of
/// transparency_d_tr's samples on the instruction after it). Locking once per rayon job of
/// tiles instead of per tile had gained: medians of 7 paired ratios, 2 threads, 0.91–1.02 in
/// two runs (spider, cube, transparency_d_tr, suzanne, teapot), one thread 0.96–1.01.
///
/// A slot keeps workers for three tile sizes, so frames that alternate between the automatic
/// choice's sizes (sparse, middling and dense scenes on one renderer) allocate none either.
struct Workers {
    slots: Vec<std::sync::Mutex<[Option<TileWorker>; WORKER_SIZES]>>,
}

/// Tile sizes a worker slot keeps a worker for: the automatic choice's three.
const WORKER_SIZES: usize = 3;

/// A team member's locked worker slot.
type WorkerSlot<'a> = std::sync::MutexGuard<'a, [Option<TileWorker>; WORKER_SIZES]>;

impl Workers {
    fn new(threads: usize) -> Workers {
        Workers {
            slots: (0..threads.max(1))
                .map(|_| std::sync::Mutex::new(std::array::from_fn(|_| None)))
                .collect(),
        }
    }

    /// Team member `member`'s slot, locked.
    fn lock(&self, member: usize) -> WorkerSlot<'_> {
        let i = member % self.slots.len();
        // A panic in another frame cannot leave a worker half-valid: every tile starts by
        // clearing what it uses, so a poisoned lock's worker is still good.
        self.slots[i].lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The slot's worker for tiles of `size` pixels, moved to the front; a size the slot
    /// has no worker for replaces the one used longest ago.
    fn worker<'s>(slot: &'s mut WorkerSlot<'_>, size: usize) -> &'s mut TileWorker {
        let fits = |w: &Option<TileWorker>| w.as_ref().is_some_and(|wk| wk.raster.size() == size);
        match slot.iter().position(fits) {
            Some(i) => slot[..=i].rotate_right(1),
            None => {
                slot.rotate_right(1);
                slot[0] = Some(TileWorker::new(size));
            }
        }
        slot[0].as_mut().expect("filled above")
    }
}

impl std::fmt::Debug for Renderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Renderer")
            .field("opts", &self.opts)
            .field("threads", &self.pool.current_num_threads())
            .finish()
    }
}

/// Per-worker scratch of the tile phase.
struct TileWorker {
    raster: TileRaster,
    gbuf: GBuffer,
    /// Linear colour, coverage 1 where something was drawn.
    color: TileColor,
    lights: TileLights,
    transparent: Vec<(f32, u32, u32)>,
    /// Multisampling: the sum of the samples' colours, of their stored depths where drawn,
    /// and how many were drawn.
    accum: TileColor,
    depth_sum: Vec<f32>,
    depth_n: Vec<f32>,
    /// The tile's depth bounds (kept here, not set up per tile: its block array is 1 KB).
    bound: DepthBound,
    /// The fused one-light pass's per-triangle set-up ([`OneLight::fill_and_shade`]).
    normals: NormalCache,
}

impl TileWorker {
    /// Sizes and clears the multisample accumulators.
    fn prepare_accum(&mut self, size: usize) {
        if self.accum.planes[0].len() != size * size {
            self.accum = TileColor::new(size);
        }
        self.accum.clear();
        for d in [&mut self.depth_sum, &mut self.depth_n] {
            d.clear();
            d.resize(size * size, 0.0);
        }
    }

    fn new(size: usize) -> TileWorker {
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
struct TileCtx<'a> {
    grid: TileGrid,
    tris: &'a FrameTris<'a>,
    scene: &'a Scene,
    layout: GBufferLayout,
    params: ShadeParams<'a>,
    /// Where [`flat_direct`] holds for the frame: the flat tiles' colours.
    flat: Option<FlatColors<'a>>,
    /// No point light and no specular material: a tile with nothing transparent shades each
    /// normal as it interpolates it, where [`OneLight`] applies (no texture, no material ids,
    /// one directional light, linear encoding).
    fuse: bool,
    lights: &'a FrameLights,
    shading: Shading,
    cluster: bool,
    /// Sample positions (sub-pixel units); one `[0, 0]` without multisampling.
    shifts: &'a [[i32; 2]],
    /// Stored value of the depth clear.
    far: f32,
    /// Counters summed over the frame's tiles.
    counters: &'a TileCounters,
    /// The instance of the tile kernels to run (what the CPU has and the options allow).
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    level: Level,
}

/// What the tile workers count for [`FrameStats`], summed over tiles.
#[derive(Default)]
struct TileCounters {
    /// Nanoseconds spent in the transparent pass.
    transparent_ns: std::sync::atomic::AtomicU64,
    /// Opaque bin entries skipped before set-up, wholly behind their tile's depth bound.
    depth_culled: std::sync::atomic::AtomicU64,
    /// The largest [`GBufferLayout::bytes_per_pixel`] a tile filled (0: none did).
    gbuffer_bytes: std::sync::atomic::AtomicUsize,
}

impl<'a> TileCtx<'a> {
    #[allow(clippy::too_many_arguments)]
    fn new(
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
    fn with_tris<'b>(&'b self, tris: &'b FrameTris<'b>) -> TileCtx<'b> {
        TileCtx { tris, ..*self }
    }
}

/// Alpha test against the materials' `map_d` cut-outs (alpha-tested triangles are always
/// stored in their chunk, so their attributes are at hand).
impl AlphaTest for FrameTris<'_> {
    fn keep(&self, id: u32, px: i32, py: i32) -> bool {
        let Some(attr) = self.attr(id) else {
            return true;
        };
        let scene = self.scene;
        let src = attr.src as usize;
        let m = &scene.materials[scene.material_of(src) as usize];
        let (Some(t), Some(tc)) = (m.alpha_map, scene.texcoords.as_ref()) else {
            return true;
        };
        let (b, _) = attr.weights(px, py);
        let [i0, i1, i2] = scene.triangles[src].map(|v| v as usize);
        let uv = tc[i0] * b.x + tc[i1] * b.y + tc[i2] * b.z;
        sample_bilinear(&scene.textures[t as usize], uv).w >= 0.5
    }
}

impl Renderer {
    /// A renderer with its own thread pool.
    pub fn new(opts: RenderOptions) -> Result<Renderer> {
        opts.validate()?;
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(opts.threads)
            .thread_name(|i| format!("tegula-{i}"))
            .build()
            .map_err(|e| Error::Internal(format!("thread pool: {e}")))?;
        let threads = pool.current_num_threads();
        let workers = Workers::new(threads);
        Ok(Renderer {
            opts,
            pool: std::sync::Arc::new(pool),
            verts: Vertices::default(),
            chunks: Vec::new(),
            lights: FrameLights::default(),
            shares: (0..threads).map(|_| Default::default()).collect(),
            workers,
            mat_flags: Vec::new(),
            batch_front: true,
        })
    }

    /// The options in use.
    pub fn options(&self) -> &RenderOptions {
        &self.opts
    }

    /// Threads in the pool: [`RenderOptions::threads`], resolved.
    pub fn threads(&self) -> usize {
        self.pool.current_num_threads()
    }

    /// Renders into an owned framebuffer.
    pub fn render(
        &mut self,
        scene: &Scene,
        camera: &Camera,
        fb: &mut Framebuffer,
    ) -> Result<FrameStats> {
        self.render_into(scene, camera, fb.target())
    }

    /// Renders into caller-owned buffers.
    pub fn render_into(
        &mut self,
        scene: &Scene,
        camera: &Camera,
        mut target: Target<'_>,
    ) -> Result<FrameStats> {
        let (w, h) = (target.width, target.height);
        let mut layout = if self.opts.full_gbuffer {
            GBufferLayout::full()
        } else {
            GBufferLayout::for_scene(scene)
        };
        layout.filter = self.opts.filter;
        let opts = self.opts.clone();
        let params = ShadeParams::new(scene, opts.encoding, opts.background);
        // The tiles' flat colours, from the front end where every flat tile will use them.
        let colors =
            (opts.shading == Shading::Deferred && opts.samples <= 1 && flat_frame(&params, layout))
                .then(|| FlatColors::new(params, layout));
        // The calling thread runs the frame and works in its parallel stages with the pool's
        // threads (`Team`), rather than waiting for the pool to run it: no hand-over at the
        // frame's start and end, each of which costs a thread wake-up.
        let (grid, vp, n_chunks, mut stats) = self.front(scene, camera, w, h, true, colors)?;
        let t2 = Instant::now();
        self.lights.prepare(scene, camera, &grid, opts.cull_lights);
        stats.light_tile_pairs = self.lights.pairs() as u64;
        let t3 = Instant::now();
        stats.light_time = t3 - t2;

        let tris = frame_tris(&self.chunks, &self.verts, scene, n_chunks, vp);
        let (shifts, n_shifts) = opts.sample_shifts(&vp);
        let counters = TileCounters::default();
        let ctx = TileCtx::new(
            grid,
            &tris,
            layout,
            &opts,
            params,
            &self.lights,
            opts.shading,
            &shifts[..n_shifts],
            &counters,
        );
        let queue = TileQueue::new(&mut target, &grid, &mut self.shares)?;
        let size = grid.tile as usize;
        let workers = &self.workers;
        let per_job = tiles_per_job(grid.tile);
        let jobs = grid.count().div_ceil(per_job);
        Team::of(&self.pool).run(jobs.saturating_sub(1), &|member| {
            let mut slot = workers.lock(member);
            // The next tile's target rows start loading while this tile works: an empty
            // tile's background fill and a drawn tile's resolve are otherwise stores that
            // each wait for their line. The next tile may be the first of the next take (a
            // take is a single tile from 46-pixel tiles up), so that take is made one tile
            // early. Each tile's rows are fetched once: the first tile's before the loop.
            let mut tiles = std::iter::from_fn(|| queue.take(member, per_job))
                .flatten()
                .peekable();
            if let Some(first) = tiles.peek() {
                first.prefetch();
            }
            while let Some(tt) = tiles.next() {
                if let Some(next) = tiles.peek() {
                    next.prefetch();
                }
                run_tile(Workers::worker(&mut slot, size), tt, &ctx);
            }
        });
        stats.tile_time = t3.elapsed();
        let load = |a: &std::sync::atomic::AtomicU64| a.load(std::sync::atomic::Ordering::Relaxed);
        stats.transparent_cpu_time = Duration::from_nanos(load(&counters.transparent_ns));
        stats.depth_culled = load(&counters.depth_culled);
        stats.gbuffer_bytes_per_pixel = DEPTH_AND_VISIBILITY.max(
            counters
                .gbuffer_bytes
                .load(std::sync::atomic::Ordering::Relaxed),
        );
        Ok(stats)
    }

    /// Renders with the reference ray caster instead of the rasterizer: one primary ray per
    /// pixel centre against `bvh` (built by [`Bvh::build`] for this scene), then the same
    /// g-buffer, deferred shading and resolve as [`Renderer::render_into`]. Depth is always
    /// stored as [`DepthFormat::D32f`] window depth.
    pub fn raytrace_into(
        &mut self,
        scene: &Scene,
        bvh: &Bvh,
        camera: &Camera,
        target: Target<'_>,
    ) -> Result<FrameStats> {
        self.raytrace_samples(scene, bvh, camera, target, 1, None)
    }

    /// The ground truth the knobs are measured against: `n × n` stratified rays per pixel
    /// (jitter-free, at the centres of an `n × n` grid of cells), each shaded like
    /// [`Renderer::raytrace_into`]'s, their linear colours averaged (background for misses)
    /// before encoding. Alpha is `coverage · 255 + (1 − coverage) · background alpha`, as
    /// multisampling resolves it. Returns the view depth (distance along the view axis) of the
    /// ray through each pixel's centre, `NaN` where it hits nothing. `n` is 1 to 64.
    pub fn reference_into(
        &mut self,
        scene: &Scene,
        bvh: &Bvh,
        camera: &Camera,
        target: Target<'_>,
        n: u32,
    ) -> Result<Vec<f32>> {
        if !(1..=64).contains(&n) {
            return Err(invalid!("{n}×{n} reference samples: use 1 to 64 per side"));
        }
        let (w, h) = (target.width as usize, target.height as usize);
        let mut view = vec![f32::NAN; w * h];
        self.raytrace_samples(scene, bvh, camera, target, n, Some(&mut view))?;
        Ok(view)
    }

    fn raytrace_samples(
        &mut self,
        scene: &Scene,
        bvh: &Bvh,
        camera: &Camera,
        mut target: Target<'_>,
        n: u32,
        view_out: Option<&mut [f32]>,
    ) -> Result<FrameStats> {
        let (w, h) = (target.width, target.height);
        crate::target::validate_size(w, h)?;
        camera.validate()?;
        validate_cheap(scene)?;
        if bvh.triangle_count() != scene.triangles.len() {
            return Err(invalid!(
                "the BVH was built for {} triangles, the scene has {}",
                bvh.triangle_count(),
                scene.triangles.len()
            ));
        }
        let layout = GBufferLayout::for_scene(scene);
        let grid = self.opts.grid(scene, w, h);
        let opts = self.opts.clone();
        let pool = std::sync::Arc::clone(&self.pool);
        pool.install(|| {
            let t0 = Instant::now();
            self.lights.prepare(scene, camera, &grid, opts.cull_lights);
            let rays = RayFrame::new(camera, w, h);
            let tris = frame_tris(&self.chunks, &self.verts, scene, 0, Viewport::new(w, h));
            let shifts = [[0, 0]];
            let counters = TileCounters::default();
            let ctx = TileCtx::new(
                grid,
                &tris,
                layout,
                &opts,
                ShadeParams::new(scene, opts.encoding, opts.background),
                &self.lights,
                Shading::Deferred,
                &shifts,
                &counters,
            );
            let tiles = split_target(&mut target, &grid)?;
            let size = grid.tile as usize;
            let want_view = view_out.is_some();
            let views: Vec<Vec<f32>> = tiles
                .into_par_iter()
                .map_init(
                    || TileWorker::new(size),
                    |wk, mut tt| {
                        let rect = grid.rect(tt.index);
                        let mut view = if want_view {
                            vec![f32::NAN; size * size]
                        } else {
                            Vec::new()
                        };
                        let centre = [0.5; 2];
                        if n == 1 {
                            raycast_tile(wk, &rect, scene, bvh, &rays, layout, centre, &mut view);
                            deferred_shade::<wide::f32x8>(wk, &ctx, tt.index, None);
                        } else {
                            let bg = ctx.params.background.map(|b| ctx.params.encoding.decode(b));
                            wk.prepare_accum(size);
                            for k in 0..n * n {
                                let o = [k % n, k / n].map(|i| (i as f64 + 0.5) / n as f64);
                                raycast_tile(wk, &rect, scene, bvh, &rays, layout, o, &mut []);
                                deferred_shade::<wide::f32x8>(wk, &ctx, tt.index, None);
                                accumulate(&mut wk.accum, &wk.color, &rect, size, bg);
                            }
                            // The centre ray last: its depth is the target's.
                            raycast_tile(wk, &rect, scene, bvh, &rays, layout, centre, &mut view);
                            average(&mut wk.color, &wk.accum, &rect, size, n * n);
                        }
                        resolve(wk, &mut tt, &ctx, None, n > 1);
                        view
                    },
                )
                .collect();
            if let Some(out) = view_out {
                out.copy_from_slice(&assemble(&grid, &views, f32::NAN));
            }
            Ok(FrameStats {
                tiles: grid.count(),
                gbuffer_bytes_per_pixel: layout.bytes_per_pixel(),
                tile_time: t0.elapsed(),
                ..FrameStats::default()
            })
        })
    }

    /// [`Renderer::raytrace_into`] an owned framebuffer.
    pub fn raytrace(
        &mut self,
        scene: &Scene,
        bvh: &Bvh,
        camera: &Camera,
        fb: &mut Framebuffer,
    ) -> Result<FrameStats> {
        self.raytrace_into(scene, bvh, camera, fb.target())
    }

    /// How many triangles cover each pixel's sample, with no depth test: the overdraw count of
    /// the conformance tests (dEQP fill rules, piglit overdraw), through the real vertex,
    /// clipping, set-up, binning and scan-conversion stages. Row-major, `width * height`.
    pub fn coverage_counts(
        &mut self,
        scene: &Scene,
        camera: &Camera,
        width: u32,
        height: u32,
    ) -> Result<Vec<u32>> {
        let pool = std::sync::Arc::clone(&self.pool);
        let r = pool.install(|| {
            let (grid, vp, n_chunks, _) = self.front(scene, camera, width, height, true, None)?;
            let tris = frame_tris(&self.chunks, &self.verts, scene, n_chunks, vp);
            let size = grid.tile as usize;
            let tiles: Vec<Vec<u32>> = (0..grid.count())
                .into_par_iter()
                .map(|tile| {
                    let rect = grid.rect(tile);
                    let mut counts = vec![0u32; size * size];
                    for (ci, chunk) in tris.chunks.iter().enumerate() {
                        for &r in chunk.bin(tile).iter().chain(chunk.transparent_bin(tile)) {
                            if let Some((t, _)) = tris.setup(ci, r) {
                                count_coverage(&rect, &t, size, &mut counts);
                            }
                        }
                    }
                    counts
                })
                .collect();
            Ok(assemble(&grid, &tiles, 0))
        });
        r
    }

    /// The pixels whose result depends on rounding: the sample lies within `tol_px` pixels of
    /// an edge of a triangle that is visible there or in front of the visible surface, or two
    /// surfaces there are closer in depth than its precision (see
    /// [`raster::mark_partial`](crate::raster::mark_partial)). A mismatch against an exact
    /// renderer anywhere else is an error. Row-major, `width * height`.
    pub fn partial_mask(
        &mut self,
        scene: &Scene,
        camera: &Camera,
        width: u32,
        height: u32,
        tol_px: f64,
    ) -> Result<Vec<bool>> {
        let pool = std::sync::Arc::clone(&self.pool);
        pool.install(|| {
            // Every triangle: one that covers no pixel centre still has edges near some.
            let (grid, vp, n_chunks, _) = self.front(scene, camera, width, height, false, None)?;
            let tris = frame_tris(&self.chunks, &self.verts, scene, n_chunks, vp);
            let size = grid.tile as usize;
            let tiles: Vec<Vec<bool>> = (0..grid.count())
                .into_par_iter()
                .map(|tile| {
                    let rect = grid.rect(tile);
                    let mut raster = TileRaster::new(size);
                    for (ci, chunk) in tris.chunks.iter().enumerate() {
                        for &r in chunk.bin(tile) {
                            if let Some((t, id)) = tris.setup(ci, r) {
                                raster.draw(&rect, &t, id, &tris);
                            }
                        }
                    }
                    let mut mask = vec![false; size * size];
                    for (ci, chunk) in tris.chunks.iter().enumerate() {
                        for &r in chunk.bin(tile) {
                            if let Some((t, id)) = tris.setup(ci, r) {
                                let tol = tol_px * vp.one as f64;
                                mark_partial(&rect, &t, id, &raster, tol, &mut mask);
                            }
                        }
                    }
                    mask
                })
                .collect();
            Ok(assemble(&grid, &tiles, false))
        })
    }

    /// Vertex phase and front end (clip, set-up, binning) into `self.chunks`; `drop_uncovered`
    /// drops the tiny triangles that cover no sample (see [`FrontParams`]).
    fn front(
        &mut self,
        scene: &Scene,
        camera: &Camera,
        w: u32,
        h: u32,
        drop_uncovered: bool,
        colors: Option<FlatColors<'_>>,
    ) -> Result<(TileGrid, Viewport, usize, FrameStats)> {
        crate::target::validate_size(w, h)?;
        camera.validate()?;
        validate_cheap(scene)?;
        let vp = self.opts.viewport(w, h, camera);
        let grid = self.opts.grid(scene, w, h);
        let m = camera.eye_relative_clip(w as f32 / h as f32);
        let mut stats = FrameStats {
            tiles: grid.count(),
            tile_size: grid.tile,
            ..FrameStats::default()
        };
        let t0 = Instant::now();
        // In batches of consecutive vertices, at most one per chunk slot, on the team.
        let np = scene.positions.len();
        let batch = crate::vertex::BATCH.max(np.div_ceil(limits::MAX_CHUNKS));
        let batches = crate::vertex::batches(&scene.positions, &mut self.verts, batch);
        let (level, eye) = (self.opts.simd.level(), camera.eye);
        let threads = self.pool.current_num_threads().max(1);
        team_items(&self.pool, &mut self.shares, batches, &|_, b| {
            crate::vertex::transform_batch_at(level, b, eye, &m, &vp)
        });
        let t1 = Instant::now();
        stats.vertex_time = t1 - t0;

        // Contiguous chunks of the input, in parallel; bins are read back in chunk order.
        let n = scene.triangles.len();
        let target_chunks = (CHUNKS_PER_THREAD * threads).min(limits::MAX_CHUNKS);
        // At least one chunk per thread, even for a small scene: the front end's time is
        // then shared, and the workers wake while it runs rather than when the tiles are
        // ready (2 threads, median of paired ratios against chunks of at least 4096 input
        // triangles: cube 0.89, teapot 0.94, spider 0.94-0.97, transparency_d_tr 0.95).
        let min_chunk = MIN_CHUNK_INPUT.min(n.div_ceil(threads)).max(1);
        let chunk_size = n
            .div_ceil(target_chunks)
            .clamp(min_chunk, limits::MAX_CHUNK_INPUT);
        let n_chunks = n.div_ceil(chunk_size).max(1);
        if self.chunks.len() < n_chunks {
            self.chunks.resize_with(n_chunks, ChunkBins::default);
        }
        let mut mat_flags = std::mem::take(&mut self.mat_flags);
        mat_flags.clear();
        mat_flags.extend(scene.materials.iter().map(|m| {
            let cutout = m.alpha_map.is_some() && scene.texcoords.is_some();
            (if cutout { FLAG_ALPHA_TEST } else { 0 })
                | (if m.opacity < 1.0 { FLAG_TRANSPARENT } else { 0 })
        }));
        let verts = &self.verts;
        let fp = FrontParams {
            vp,
            grid,
            cull_back: self.opts.cull_back_faces,
            mat_flags: &mat_flags,
            any_flags: mat_flags.iter().any(|&f| f != 0),
            // One pass over a byte per vertex, against three loads per triangle.
            any_outside: verts.outcode.iter().fold(0, |a, &o| a | o) != 0,
            eye: camera.eye,
            eye_rel_clip: m,
            drop_uncovered: drop_uncovered && vp.sample_margin == 0,
            batch: self.batch_front,
            level: self.opts.simd.level(),
            colors,
        };
        team_items(
            &self.pool,
            &mut self.shares,
            self.chunks[..n_chunks].iter_mut(),
            &|ci, chunk| {
                let lo = (ci * chunk_size).min(n);
                let hi = ((ci + 1) * chunk_size).min(n);
                front_end(chunk, scene, lo..hi, verts, &fp);
            },
        );
        stats.front_time = t1.elapsed();
        self.mat_flags = mat_flags;
        for c in &self.chunks[..n_chunks] {
            stats.front += c.stats;
        }
        Ok((grid, vp, n_chunks, stats))
    }
}

/// The frame's triangles as the tiles read them: the first `n_chunks` chunks' bins, over the
/// vertex phase's `verts`. (A function of the fields, not a method, so that the tile phase can
/// still borrow the renderer's other fields mutably.)
fn frame_tris<'a>(
    chunks: &'a [ChunkBins],
    verts: &'a Vertices,
    scene: &'a Scene,
    n_chunks: usize,
    vp: Viewport,
) -> FrameTris<'a> {
    FrameTris {
        chunks: &chunks[..n_chunks],
        scene,
        verts,
        vp,
        shift: [0, 0],
    }
}

/// Puts per-tile buffers (`tile × tile`, row-major) together into one row-major image.
fn assemble<T: Copy>(grid: &TileGrid, tiles: &[Vec<T>], fill: T) -> Vec<T> {
    let (w, size) = (grid.width as usize, grid.tile as usize);
    let mut out = vec![fill; w * grid.height as usize];
    for (tile, m) in tiles.iter().enumerate() {
        let r = grid.rect(tile);
        for y in 0..r.h as usize {
            let row = (r.y0 as usize + y) * w + r.x0 as usize;
            out[row..row + r.w as usize].copy_from_slice(&m[y * size..y * size + r.w as usize]);
        }
    }
    out
}

/// O(1)-per-array checks every frame; per-index checks happen in the front end, where a bad
/// triangle is dropped rather than failing the frame.
fn validate_cheap(scene: &Scene) -> Result<()> {
    let nv = scene.positions.len();
    if scene.triangles.len() > limits::MAX_TRIANGLES {
        return Err(Error::Capacity(format!(
            "{} triangles exceed {}",
            scene.triangles.len(),
            limits::MAX_TRIANGLES
        )));
    }
    match &scene.normals {
        crate::scene::Normals::PerVertex(n) if n.len() != nv => {
            return Err(invalid!("{} normals for {nv} vertices", n.len()))
        }
        crate::scene::Normals::PerTriangle(n) if n.len() != scene.triangles.len() => {
            return Err(invalid!(
                "{} face normals for {} triangles",
                n.len(),
                scene.triangles.len()
            ))
        }
        _ => {}
    }
    if scene.texcoords.as_ref().is_some_and(|t| t.len() != nv) {
        return Err(invalid!(
            "texture coordinates do not match the {nv} vertices"
        ));
    }
    if scene.materials.is_empty() || scene.materials.len() > u16::MAX as usize + 1 {
        return Err(invalid!(
            "{} materials (1 to 65536 supported)",
            scene.materials.len()
        ));
    }
    if !scene.triangle_materials.is_empty()
        && scene.triangle_materials.len() != scene.triangles.len()
    {
        return Err(invalid!("material ids do not match the triangles"));
    }
    if scene
        .triangle_materials
        .iter()
        .any(|&m| m as usize >= scene.materials.len())
    {
        return Err(invalid!("a triangle's material id is out of range"));
    }
    for t in &scene.textures {
        if t.width == 0 || t.height == 0 || t.texels.len() != t.width as usize * t.height as usize {
            return Err(invalid!(
                "texture {} has {} texels for {}x{}",
                t.name,
                t.texels.len(),
                t.width,
                t.height
            ));
        }
    }
    for m in &scene.materials {
        for t in [m.diffuse_map, m.alpha_map].into_iter().flatten() {
            if t as usize >= scene.textures.len() {
                return Err(invalid!("material {} uses missing texture {t}", m.name));
            }
        }
    }
    if scene.lights.points.len() > limits::MAX_POINT_LIGHTS {
        return Err(Error::Capacity(format!(
            "{} point lights",
            scene.lights.points.len()
        )));
    }
    Ok(())
}

/// Front-end chunks per thread, for a scene large enough ([`MIN_CHUNK_INPUT`]). Each member
/// works off its own chunks first, then takes the others' last ones; the chunks' costs differ
/// (where the mesh is on screen), so the team ends its front end a chunk's time apart at worst.
/// sphere_1m at 2 threads, medians of 8 frames: the two members finished 0.95–1.11 ms apart
/// with 4 chunks per thread and 0.19–0.46 ms with 8 or 16, of a 10–16 ms front end; one thread
/// ran 0.05% more instructions with 8 (sphere_100k).
const CHUNKS_PER_THREAD: usize = 8;

/// Input triangles per front-end chunk at the least, once the scene has that many per thread:
/// each chunk costs a counting sort over every tile, and each tile a look at every chunk's bin.
const MIN_CHUNK_INPUT: usize = 4096;

/// What the front end needs besides the scene and the vertices.
struct FrontParams<'a> {
    vp: Viewport,
    grid: TileGrid,
    cull_back: bool,
    mat_flags: &'a [u32],
    /// Some material has flags (cut-out or transparent).
    any_flags: bool,
    /// Some vertex lies outside a clip plane, or is not finite (an outcode other than 0).
    any_outside: bool,
    eye: glam::Vec3,
    eye_rel_clip: glam::Mat4,
    /// Drop opaque triangles of at most 2 × 2 pixels that cover no pixel centre
    /// ([`covers_a_centre`]); only where every sample lies on a pixel centre.
    drop_uncovered: bool,
    /// Classify eight triangles at a time ([`classify8`]); off only to test that it changes
    /// nothing.
    batch: bool,
    /// The build of the front end to run (what the CPU has and the options allow).
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    level: Level,
    /// Flat frames ([`flat_frame`]): the colours of the triangles binned by reference are
    /// computed here, eight per shader call, rather than in every tile that draws them.
    colors: Option<FlatColors<'a>>,
}

fn front_end(
    chunk: &mut ChunkBins,
    scene: &Scene,
    range: std::ops::Range<usize>,
    v: &Vertices,
    fp: &FrontParams<'_>,
) {
    #[cfg(target_arch = "x86_64")]
    match fp.level {
        // SAFETY: `Simd::level` returns a level only where `has_avx512()` / `has_avx2()`
        // found every feature its entry point is compiled for.
        Level::Avx512 => return unsafe { front_end_avx512(chunk, scene, range, v, fp) },
        // SAFETY: as above.
        Level::Avx2 => return unsafe { front_end_avx2(chunk, scene, range, v, fp) },
        Level::Baseline => {}
    }
    front_end_impl::<wide::f32x8>(chunk, scene, range, v, fp)
}

/// [`front_end`] compiled for the AVX2 tier (with the set-up functions inlined into it), in
/// AVX2 lanes.
///
/// # Safety
/// The CPU must have the AVX2 tier's features ([`crate::simd::has_avx2`]).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,bmi1,bmi2,lzcnt,popcnt")]
unsafe fn front_end_avx2(
    chunk: &mut ChunkBins,
    scene: &Scene,
    range: std::ops::Range<usize>,
    v: &Vertices,
    fp: &FrontParams<'_>,
) {
    front_end_impl::<crate::simd::avx2::F>(chunk, scene, range, v, fp)
}

/// [`front_end`] compiled for the AVX-512 tier, in AVX2 lanes.
///
/// # Safety
/// The CPU must have the AVX-512 tier's features ([`crate::simd::has_avx512`]).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,bmi1,bmi2,lzcnt,popcnt,avx512f,avx512vl,avx512bw,avx512dq")]
unsafe fn front_end_avx512(
    chunk: &mut ChunkBins,
    scene: &Scene,
    range: std::ops::Range<usize>,
    v: &Vertices,
    fp: &FrontParams<'_>,
) {
    front_end_impl::<crate::simd::avx2::F512>(chunk, scene, range, v, fp)
}

/// The front end over `range`, in the lanes `F`: eight triangles at a time, classified together
/// by [`classify8`], except that a triangle it cannot decide (one to clip, one with a bad index
/// or a stored set-up, or a large one) takes [`front_one`]. Either way each triangle's verdict,
/// counters and bin entries are those of [`front_one`], in submission order. On sphere_1m, whose
/// triangles are kept, empty or uncovered in no pattern, that took the front end from 24.2 to
/// 16.9 ms at one thread.
#[inline(always)]
fn front_end_impl<F: F8>(
    chunk: &mut ChunkBins,
    scene: &Scene,
    range: std::ops::Range<usize>,
    v: &Vertices,
    fp: &FrontParams<'_>,
) {
    chunk.clear();
    chunk.prepare_colors(range.clone(), fp.colors.is_some());
    let mut f = FrontState {
        // Samples off pixel centres may cover pixels of a tile whose centres the edges miss.
        slack: (fp.vp.sample_margin > 0) as i32,
        poly: Polygon::default(),
        st: FrontStats::default(),
    };
    let nv = v.screen.len();
    let mut src = range.start;
    while src < range.end {
        if range.end - src < 8 || !fp.batch {
            front_one::<F>(&mut f, chunk, scene, src, v, fp);
            src += 1;
            continue;
        }
        // The batch's lanes that classify8 can decide: valid indices, every corner inside
        // every plane, opaque without cut-outs (binned by reference). The last two tests only
        // where the frame has a corner outside, or a material with flags.
        let mut corners = Corners8::default();
        let mut plain = 0u32;
        for l in 0..8 {
            let t = scene.triangles[src + l];
            let [i0, i1, i2] = [t[0] as usize, t[1] as usize, t[2] as usize];
            if i0 >= nv || i1 >= nv || i2 >= nv {
                continue;
            }
            if fp.any_outside && v.outcode[i0] | v.outcode[i1] | v.outcode[i2] != 0
                || fp.any_flags && fp.mat_flags[scene.material_of(src + l) as usize] != 0
            {
                continue;
            }
            corners.set(0, l, &v.screen[i0]);
            corners.set(1, l, &v.screen[i1]);
            corners.set(2, l, &v.screen[i2]);
            plain |= 1 << l;
        }
        let (verdicts, bbox) = classify8::<F>(&corners, &fp.vp, fp.cull_back, fp.drop_uncovered);
        // The lanes classify8 decided are counted by their masks; the others take
        // `front_one`, in submission order among the kept ones.
        let fallback = (!plain | verdicts.large) & 0xff;
        f.st.count8(&verdicts, plain);
        let mut todo = (verdicts.keep & plain) | fallback;
        while todo != 0 {
            let l = todo.trailing_zeros() as usize;
            todo &= todo - 1;
            if fallback >> l & 1 != 0 {
                front_one::<F>(&mut f, chunk, scene, src + l, v, fp);
                continue;
            }
            let b = [bbox[0][l], bbox[1][l], bbox[2][l], bbox[3][l]];
            // The corners again, re-ordered by `classify_binned` (classify8 keeps no
            // re-ordered copy), only for a box spanning several tiles.
            let setup = || {
                let sv = source_corners(&v.screen, &scene.triangles[src + l])
                    .expect("a plain lane's indices were checked");
                raster_setup(&classify_binned(sv, &fp.vp), &fp.vp, 0)
            };
            bin_by_ref(chunk, fp, f.slack, src + l, b, setup);
        }
        src += 8;
    }
    if let Some(colors) = &fp.colors {
        // The colours of the triangles binned by reference, eight per shader call.
        let pending = std::mem::take(&mut chunk.pending);
        for b in pending.chunks(8) {
            let src = std::array::from_fn(|l| b[l.min(b.len() - 1)] as usize);
            let c = colors.of_sources8::<F>(src);
            for (&s, &c) in b.iter().zip(&c) {
                chunk.set_color(s as usize, c);
            }
        }
        chunk.pending = pending;
    }
    chunk.finish(&fp.grid);
    let bins = chunk.stats.bin_entries;
    chunk.stats = f.st;
    chunk.stats.bin_entries = bins;
}

/// What the front end carries from triangle to triangle.
struct FrontState {
    /// `slack` of [`ChunkBins::push`].
    slack: i32,
    /// The clipper's output, reused.
    poly: Polygon,
    /// The counters so far.
    st: FrontStats,
}

impl FrontStats {
    /// Counts a rejection.
    #[inline(always)]
    fn count(&mut self, e: Rejected) {
        match e {
            Rejected::Degenerate => self.degenerate += 1,
            Rejected::BackFace => self.backface += 1,
            Rejected::NoSamples => self.no_samples += 1,
            Rejected::NonFinite => self.nonfinite += 1,
        }
    }

    /// Counts the verdicts of `classify8` in the lanes `lanes` (the undecided ones, `large`,
    /// are counted where `front_one` takes them).
    #[inline(always)]
    fn count8(&mut self, v: &Verdicts8, lanes: u32) {
        let n = |m: u32| u64::from((m & lanes).count_ones());
        self.input += n(!v.large);
        self.setup += n(v.keep);
        self.uncovered += n(v.uncovered);
        self.degenerate += n(v.degenerate);
        self.backface += n(v.backface);
        self.no_samples += n(v.no_samples);
        self.nonfinite += n(v.nonfinite);
    }
}

/// Bins source triangle `src`, classified with pixel box `bbox`, by reference. Its raster
/// set-up (`setup`) is made only for a box spanning several tiles, to skip those its edges
/// miss. In a flat frame it also joins the chunk's triangles whose colours are pending.
#[inline(always)]
fn bin_by_ref(
    chunk: &mut ChunkBins,
    fp: &FrontParams<'_>,
    slack: i32,
    src: usize,
    bbox: [i32; 4],
    setup: impl FnOnce() -> TriSetup,
) {
    chunk.push_source(src as u32, bbox, &fp.grid, slack, setup);
    if fp.colors.is_some() {
        chunk.pending.push(src as u32);
    }
}

/// The front end of source triangle `src` alone: validation, the trivial reject against the
/// outcodes, then classification and binning by reference, or set-up and storing (clipped
/// pieces, cut-out and transparent triangles).
#[inline(always)]
fn front_one<F: F8>(
    f: &mut FrontState,
    chunk: &mut ChunkBins,
    scene: &Scene,
    src: usize,
    v: &Vertices,
    fp: &FrontParams<'_>,
) {
    let (vp, grid, cull_back) = (&fp.vp, &fp.grid, fp.cull_back);
    let slack = f.slack;
    let st = &mut f.st;
    st.input += 1;
    let t = scene.triangles[src];
    let Some(sv) = source_corners(&v.screen, &t) else {
        st.invalid += 1;
        return;
    };
    let [i0, i1, i2] = [t[0] as usize, t[1] as usize, t[2] as usize];
    let (o0, o1, o2) = (v.outcode[i0], v.outcode[i1], v.outcode[i2]);
    if (o0 | o1 | o2) & OUT_NONFINITE != 0 {
        st.nonfinite += 1;
        return;
    }
    if o0 & o1 & o2 != 0 {
        st.culled_outside += 1;
        return;
    }
    let flags = fp.mat_flags[scene.material_of(src) as usize];
    let emit = |sv: [SetupVertex; 3], st: &mut FrontStats, chunk: &mut ChunkBins| match setup_stored(
        sv, vp, cull_back, src as u32, flags,
    ) {
        Ok((ts, ta, key)) => {
            st.setup += 1;
            chunk.push(ts, ta, key, grid, slack, flags & FLAG_TRANSPARENT != 0)
        }
        Err(e) => st.count(e),
    };
    if o0 | o1 | o2 == 0 {
        if flags != 0 {
            // Cut-out and transparent triangles are stored set-up.
            emit(sv, st, chunk);
            return;
        }
        match classify(sv, vp, cull_back) {
            Ok(c) if fp.drop_uncovered && !covers_a_centre(&c, vp) => st.uncovered += 1,
            Ok(c) => {
                st.setup += 1;
                bin_by_ref(chunk, fp, slack, src, c.bbox, || raster_setup(&c, vp, 0));
            }
            Err(e) => st.count(e),
        }
    } else {
        st.clipped += 1;
        let clip64 = |i: usize| {
            let c = clip_of(scene.positions[i], fp.eye, &fp.eye_rel_clip);
            if c.is_finite() {
                c.as_dvec4()
            } else {
                transform64(scene.positions[i], fp.eye, &fp.eye_rel_clip)
            }
        };
        // Corners outside a plane have garbage screen vertices, but the clipper never marks
        // them as originals.
        let originals = [v.screen[i0], v.screen[i1], v.screen[i2]];
        if clip_triangle([clip64(i0), clip64(i1), clip64(i2)], vp, &mut f.poly) {
            for fan in f.poly.fan() {
                let sv = fan.map(|c| SetupVertex::clipped(&c, &originals, vp));
                emit(sv, st, chunk);
            }
        }
    }
}

/// The tile phase of one tile: per sample position the opaque pass (deferred or forward) and
/// the transparent pass, then the resolve.
fn run_tile(wk: &mut TileWorker, tt: TileTarget<'_>, c: &TileCtx<'_>) {
    #[cfg(target_arch = "x86_64")]
    match c.level {
        // SAFETY: `Simd::level` returns a level only where `has_avx512()` / `has_avx2()`
        // found every feature its entry point is compiled for.
        Level::Avx512 => return unsafe { run_tile_avx512(wk, tt, c) },
        // SAFETY: as above.
        Level::Avx2 => return unsafe { run_tile_avx2(wk, tt, c) },
        Level::Baseline => {}
    }
    run_tile_v::<wide::f32x8>(wk, tt, c)
}

/// [`run_tile`] with the AVX2 lanes: the whole tile phase is inlined into this one function,
/// so all of it is compiled for the AVX2 tier.
///
/// # Safety
/// The CPU must have the AVX2 tier's features ([`crate::simd::has_avx2`]).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,bmi1,bmi2,lzcnt,popcnt")]
unsafe fn run_tile_avx2(wk: &mut TileWorker, tt: TileTarget<'_>, c: &TileCtx<'_>) {
    run_tile_v::<crate::simd::avx2::F>(wk, tt, c)
}

/// [`run_tile_avx2`] compiled for the AVX-512 tier: the same 8-lane kernels with 32 vector
/// registers and mask registers.
///
/// # Safety
/// The CPU must have the AVX-512 tier's features ([`crate::simd::has_avx512`]).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,bmi1,bmi2,lzcnt,popcnt,avx512f,avx512vl,avx512bw,avx512dq")]
unsafe fn run_tile_avx512(wk: &mut TileWorker, tt: TileTarget<'_>, c: &TileCtx<'_>) {
    run_tile_v::<crate::simd::avx2::F512>(wk, tt, c)
}

/// [`run_tile`] in the lanes `F`.
#[inline(always)]
fn run_tile_v<F: F8>(wk: &mut TileWorker, mut tt: TileTarget<'_>, c: &TileCtx<'_>) {
    let tile = tt.index;
    let rect = c.grid.rect(tile);
    // Nothing binned here: the background, written straight to the target.
    if c.tris
        .chunks
        .iter()
        .all(|ch| ch.bin(tile).is_empty() && ch.transparent_bin(tile).is_empty())
    {
        tt.color.fill(c.params.background);
        if let Some(depth) = tt.depth.as_mut() {
            depth.fill(c.far);
        }
        return;
    }
    if c.shifts.len() == 1 {
        if draw_tile::<F>(wk, c, tile, &rect, Some(&mut tt.color)) {
            resolve_depth(wk, &mut tt, c, None);
        } else {
            resolve(wk, &mut tt, c, None, false);
        }
        return;
    }
    let size = c.grid.tile as usize;
    let bg = c.params.background.map(|b| c.params.encoding.decode(b));
    wk.prepare_accum(size);
    for &shift in c.shifts {
        let tris = c.tris.with_shift(shift);
        let cs = c.with_tris(&tris);
        draw_tile::<F>(wk, &cs, tile, &rect, None);
        accumulate(&mut wk.accum, &wk.color, &rect, size, bg);
        let depth: &[f32] = bytemuck::cast_slice(&wk.raster.depth);
        for ((s, n), &d) in wk.depth_sum.iter_mut().zip(&mut wk.depth_n).zip(depth) {
            // The clear value never passes LESS, so any other value was drawn. Added as 0 or
            // 1 with no branch: a conditional store becomes `vmaskmovps` (see `simd::avx2`).
            let drawn = d != c.far;
            *s += if drawn { d } else { 0.0 };
            *n += f32::from(u8::from(drawn));
        }
    }
    average(&mut wk.color, &wk.accum, &rect, size, c.shifts.len() as u32);
    let mut depth = std::mem::take(&mut wk.depth_sum);
    for (s, &n) in depth.iter_mut().zip(&wk.depth_n) {
        *s = if n > 0.0 { *s / n } else { c.far };
    }
    resolve(wk, &mut tt, c, Some(&depth), true);
    wk.depth_sum = depth;
}

/// Adds one sample's colour to the sums: lit colour where something was drawn, the background
/// elsewhere; coverage counts drawn samples.
fn accumulate(sum: &mut TileColor, one: &TileColor, rect: &TileRect, size: usize, bg: [f32; 4]) {
    let [sr, sg, sb, sa] = &mut sum.planes;
    let [r, g, b, a] = &one.planes;
    for y in 0..rect.h as usize {
        for i in y * size..y * size + rect.w as usize {
            let hit = a[i] > 0.0;
            sr[i] += if hit { r[i] } else { bg[0] };
            sg[i] += if hit { g[i] } else { bg[1] };
            sb[i] += if hit { b[i] } else { bg[2] };
            sa[i] += if hit { 1.0 } else { 0.0 };
        }
    }
}

/// The mean of `n` accumulated samples: colour, and coverage in `a`.
fn average(out: &mut TileColor, sum: &TileColor, rect: &TileRect, size: usize, n: u32) {
    let inv = 1.0 / n as f32;
    for (o, s) in out.planes.iter_mut().zip(&sum.planes) {
        for y in 0..rect.h as usize {
            for i in y * size..y * size + rect.w as usize {
                o[i] = s[i] * inv;
            }
        }
    }
}

/// One sample position's opaque and transparent passes over a tile, into `wk.color`; or, given
/// the tile's target rows and where the tile allows it (deferred, nothing transparent, lit by
/// the 8-wide directional shader), shaded and encoded straight into them, returning true.
#[inline(always)]
fn draw_tile<F: F8>(
    wk: &mut TileWorker,
    c: &TileCtx<'_>,
    tile: usize,
    rect: &TileRect,
    target: Option<&mut TileWindow<'_, [u8; 4]>>,
) -> bool {
    let rect = *rect;
    let transparent = c
        .tris
        .chunks
        .iter()
        .any(|ch| !ch.transparent_bin(tile).is_empty());
    match c.shading {
        Shading::Deferred => {
            let mut target = target.filter(|_| !transparent);
            if let (Some(rows), Some(colors)) = (target.as_deref_mut(), c.flat) {
                // One colour per triangle: the rasterizer writes the colours themselves, so no
                // g-buffer and no per-pixel shading.
                wk.raster.clear_values(c.far, colors.background());
                let mut draw = DrawDepth::<F> {
                    tris: c.tris,
                    colors: Some(colors),
                    lanes: std::marker::PhantomData,
                };
                draw_bins::<F>(&mut wk.raster, &mut wk.bound, c, tile, &rect, &mut draw);
                flat_values_to_target(&rect, &wk.raster, rows);
                return true;
            }
            wk.raster.clear_to(c.far);
            let mut draw = DrawDepth::<F> {
                tris: c.tris,
                colors: None,
                lanes: std::marker::PhantomData,
            };
            let drawn = draw_bins::<F>(&mut wk.raster, &mut wk.bound, c, tile, &rect, &mut draw);
            if let Some(rows) = target.as_deref_mut().filter(|_| c.fuse) {
                // The normal is the shader's only input: shaded as it is interpolated, with
                // no g-buffer in between.
                if let Some(one) = OneLight::<F>::of(&c.params, c.layout) {
                    let cache = &mut wk.normals;
                    cache.batch_for(drawn, &rect);
                    one.fill_and_shade(c.layout, &rect, &wk.raster, c.tris, c.scene, cache, rows);
                    return true;
                }
            }
            wk.gbuf
                .fill_v::<F>(c.layout, &rect, &wk.raster, c.tris, c.scene);
            c.counters.gbuffer_bytes.fetch_max(
                c.layout.bytes_per_pixel(),
                std::sync::atomic::Ordering::Relaxed,
            );
            if deferred_shade::<F>(wk, c, tile, target) {
                return true;
            }
        }
        Shading::Forward => {
            wk.raster.clear_to(c.far);
            forward_tile(wk, c, tile, &rect)
        }
    }
    if transparent {
        let t = Instant::now();
        transparent_pass(wk, c, tile, &rect);
        c.counters.transparent_ns.fetch_add(
            t.elapsed().as_nanos() as u64,
            std::sync::atomic::Ordering::Relaxed,
        );
    }
    false
}

/// Sets up every opaque bin entry of `tile`, chunk by chunk in submission order, and hands it
/// to `draw` with the tile's depth buffer, except the triangles that lie wholly behind the
/// [`DepthBound`] (counted in the context's `depth_culled`). Returns how many it handed to
/// `draw`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn draw_bins<F: F8>(
    raster: &mut TileRaster,
    bound: &mut DepthBound,
    c: &TileCtx<'_>,
    tile: usize,
    rect: &TileRect,
    draw: &mut impl DrawTri,
) -> usize {
    let entries: usize = c.tris.chunks.iter().map(|ch| ch.bin(tile).len()).sum();
    if entries <= DepthBound::first_refresh(entries) as usize {
        // Too few entries for a refresh: no bound would hide anything.
        let mut culled = 0;
        for (ci, chunk) in c.tris.chunks.iter().enumerate() {
            let bin = chunk.bin(tile);
            culled +=
                draw_entries::<F>(raster, rect, c, ci, bin, 0..bin.len(), &NothingHidden, draw);
        }
        return entries - culled as usize;
    }
    bound.reset(
        c.far,
        c.tris.vp.depth.unorm_scale().is_some(),
        rect,
        entries,
    );
    let mut culled = 0u64;
    for (ci, chunk) in c.tris.chunks.iter().enumerate() {
        let bin = chunk.bin(tile);
        let mut k = 0;
        while k < bin.len() {
            // Up to the next refresh, a loop without the refresh in it: as an out-of-line call
            // there it cost the loop its vector registers (+3% instructions on grid_100k).
            let end = bin.len().min(k + bound.left());
            culled += draw_entries::<F>(raster, rect, c, ci, bin, k..end, bound, draw);
            bound.advance::<F>(end - k, raster);
            k = end;
        }
    }
    if culled > 0 {
        c.counters
            .depth_culled
            .fetch_add(culled, std::sync::atomic::Ordering::Relaxed);
    }
    entries - culled as usize
}

/// Fewest bin entries set up together ([`FrameTris::setup8`]); shorter runs are set up one by
/// one. Of 2, 3 and 4, 4 ran the fewest instructions on suzanne and cornell_box_sphere
/// (callgrind), whose tiles hold few entries each; 6 and 8 more (both measured on earlier forms
/// of [`draw_entries`]).
const BATCH_MIN: usize = 4;

/// Sets up and draws entries `range` of chunk `ci`'s bin `bin`, in order, eight at a time where
/// there are at least [`BATCH_MIN`]; returns how many `bound` hid.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn draw_entries<F: F8>(
    raster: &mut TileRaster,
    rect: &TileRect,
    c: &TileCtx<'_>,
    ci: usize,
    bin: &[TriRef],
    range: std::ops::Range<usize>,
    bound: &impl Occlusion,
    draw: &mut impl DrawTri,
) -> u64 {
    let mut culled = 0;
    let mut k = range.start;
    while k < range.end {
        let n = (range.end - k).min(LANES);
        let Some(refs) = bin.get(k..k + n) else {
            break;
        };
        // Later entries' triangles and corners, while these are drawn: a tile's triangles lie
        // scattered through the scene's arrays, and each would cost a cache miss.
        for &ahead in bin
            .get(k + PREFETCH_AHEAD..)
            .unwrap_or_default()
            .iter()
            .take(n)
        {
            c.tris.prefetch(ci, ahead);
        }
        // A loop per kind of set-up, each with its own `draw`: one loop choosing the set-up per
        // entry ran more instructions (grid_100k 121.9 and, with the batch built in place,
        // 123.6 M per frame, against 119.9).
        if n >= BATCH_MIN {
            let batch = c.tris.setup8::<F>(refs, bound);
            for (l, &r) in refs.iter().enumerate() {
                match c.tris.setup_in(ci, &batch, l, r, bound) {
                    Some((t, id)) => draw.draw(raster, rect, &t, ci, id),
                    None => culled += 1,
                }
            }
        } else {
            for &r in refs {
                match c.tris.setup_before(ci, r, bound) {
                    Some((t, id)) => draw.draw(raster, rect, &t, ci, id),
                    None => culled += 1,
                }
            }
        }
        k += n;
    }
    culled
}

/// The forward path's opaque pass over a tile: every fragment that passes is shaded when it is
/// drawn. Out of line and in `wide`'s lanes, like the per-fragment shading (`draw_each`,
/// `shade_fragment`) it mostly runs: inlined beside the deferred path it made each dispatched
/// tile kernel a quarter longer (17.6k lines of disassembly, 13.5k without it).
#[inline(never)]
fn forward_tile(wk: &mut TileWorker, c: &TileCtx<'_>, tile: usize, rect: &TileRect) {
    // Every binned light: the depth range is unknown until the tile is drawn.
    wk.lights.build(c.lights, tile, 0.0, f32::MAX, false);
    wk.color.clear();
    let size = wk.raster.size();
    let mut draw = DrawShaded {
        c,
        color: &mut wk.color,
        lights: &wk.lights,
        size,
    };
    draw_bins::<wide::f32x8>(&mut wk.raster, &mut wk.bound, c, tile, rect, &mut draw);
}

/// What [`draw_bins`] does with each triangle it sets up. A trait with an
/// `#[inline(always)]` method rather than a closure: a closure stayed a call per triangle
/// (grid_100k: 150 → 276 M instructions per frame).
trait DrawTri {
    fn draw(
        &mut self,
        raster: &mut TileRaster,
        rect: &TileRect,
        t: &TriSetup,
        chunk: usize,
        id: u32,
    );
}

/// Deferred shading: depth and visibility only; with `colors`, each triangle's colour in
/// place of its id.
struct DrawDepth<'a, 'c, F> {
    tris: &'a FrameTris<'a>,
    colors: Option<FlatColors<'c>>,
    lanes: std::marker::PhantomData<F>,
}

impl<F: F8> DrawTri for DrawDepth<'_, '_, F> {
    #[inline(always)]
    fn draw(
        &mut self,
        raster: &mut TileRaster,
        rect: &TileRect,
        t: &TriSetup,
        chunk: usize,
        id: u32,
    ) {
        let value = match &self.colors {
            Some(c) => c.get::<F>(chunk, id, self.tris),
            None => id,
        };
        raster.draw_value_v::<F>(rect, t, id, value, self.tris);
    }
}

/// Forward shading: every fragment that passes is shaded into the tile's colour.
struct DrawShaded<'a, 'c> {
    c: &'a TileCtx<'c>,
    color: &'a mut TileColor,
    lights: &'a TileLights,
    size: usize,
}

impl DrawTri for DrawShaded<'_, '_> {
    #[inline(always)]
    fn draw(&mut self, raster: &mut TileRaster, rect: &TileRect, t: &TriSetup, _: usize, id: u32) {
        let c = self.c;
        let Some(attr) = c.tris.attr(id) else {
            return;
        };
        let (data, np) = TriData::with_planes(c.scene, c.layout, &attr);
        let (color, lights, size) = (&mut *self.color, self.lights, self.size);
        raster.draw_each(rect, t, id, c.tris, |x, y| {
            color.set(
                y * size + x,
                shade_fragment(c, lights, &attr, &data, &np, rect, x, y),
            );
        });
    }
}

/// How many bin entries ahead of a group's first the tile loop starts prefetching, a group's
/// worth. Prefetching the entries right after the group instead (one to three ahead in the
/// short groups of a small scene) took spider to 1.07 of the time before the eight-lane set-up,
/// and this distance to 1.00 (one thread, medians of 11 paired ratios, three builds); at 2
/// threads this distance ran suzanne 0.91, cornell_box_sphere 0.95 and spider 1.02 of that
/// form's time (medians of 9 paired ratios).
const PREFETCH_AHEAD: usize = 4;

/// Forward shading of one fragment of a set-up triangle at tile-local `(x, y)`.
#[inline]
#[allow(clippy::too_many_arguments)]
fn shade_fragment(
    c: &TileCtx<'_>,
    lights: &TileLights,
    attr: &crate::setup::TriAttr,
    data: &TriData<'_>,
    np: &NormalPlanes,
    rect: &TileRect,
    x: usize,
    y: usize,
) -> [f32; 4] {
    let (px, py) = (rect.x0 + x as i32, rect.y0 + y as i32);
    let s = data.sample_px(attr, np, px, py);
    let w = s.view_depth;
    let list = if c.layout.view_depth {
        lights.for_depth(w)
    } else {
        &[]
    };
    let col = shade_sample(
        c.scene,
        c.lights,
        list,
        &s,
        px as f32,
        py as f32,
        c.layout.view_depth,
    );
    [col.x, col.y, col.z, 1.0]
}

/// Deferred shading of a tile whose raster buffers and g-buffer are filled, into `wk.color`;
/// or, given the tile's target rows, encoded straight into them where [`shade_tile_to_target`]
/// can. True if the colour went to the target.
#[inline(always)]
fn deferred_shade<F: F8>(
    wk: &mut TileWorker,
    c: &TileCtx<'_>,
    tile: usize,
    target: Option<&mut TileWindow<'_, [u8; 4]>>,
) -> bool {
    let rect = c.grid.rect(tile);
    let size = c.grid.tile as usize;
    let (lo, hi) = if c.layout.view_depth && c.lights.has_points() {
        tile_depth_range(&rect, &wk.raster, &wk.gbuf, size)
    } else {
        (1.0, 0.0)
    };
    wk.lights.build(c.lights, tile, lo, hi, c.cluster);
    if let Some(rows) = target {
        if shade_tile_to_target::<F>(
            &c.params, &wk.lights, &rect, &wk.raster, &wk.gbuf, size, rows,
        ) {
            return true;
        }
    }
    shade_tile(
        &c.params,
        c.lights,
        &wk.lights,
        &rect,
        &wk.raster,
        &wk.gbuf,
        size,
        &mut wk.color,
    );
    false
}

/// The forward pass for transparent triangles: sorted back to front by their mean view depth
/// (ties in submission order), depth-tested against the opaque depth without writing it, shaded
/// per fragment and blended `α·src + (1 − α)·dst` in linear colour.
fn transparent_pass(wk: &mut TileWorker, c: &TileCtx<'_>, tile: usize, rect: &TileRect) {
    wk.transparent.clear();
    for (ci, chunk) in c.tris.chunks.iter().enumerate() {
        for &r in chunk.transparent_bin(tile) {
            let l = r & !STORED;
            wk.transparent
                .push((chunk.depth_keys[l as usize], ci as u32, l));
        }
    }
    if wk.transparent.is_empty() {
        return;
    }
    // Stable: equal keys keep submission order.
    wk.transparent.sort_by(|a, b| b.0.total_cmp(&a.0));
    // All binned lights: transparent surfaces lie anywhere in front of the opaque depth.
    wk.lights.build(c.lights, tile, 0.0, f32::MAX, false);
    let size = wk.raster.size();
    let bg = c.params.background.map(|b| c.params.encoding.decode(b));
    for &(_, ci, l) in &wk.transparent {
        let Some((tri, attr)) = c.tris.stored(ci as usize, l) else {
            continue;
        };
        let attr = &attr;
        let opacity = c.scene.materials[c.scene.material_of(attr.src as usize) as usize].opacity;
        let id = stored_id(ci as usize, l);
        let (data, np) = TriData::with_planes(c.scene, c.layout, attr);
        let (color, lights) = (&mut wk.color, &wk.lights);
        wk.raster.test_each(rect, &tri, id, c.tris, |x, y, _| {
            let src = shade_fragment(c, lights, attr, &data, &np, rect, x, y);
            let i = y * size + x;
            let dst = color.get(i);
            let under = if dst[3] > 0.0 {
                [dst[0], dst[1], dst[2]]
            } else {
                [bg[0], bg[1], bg[2]]
            };
            let mut out = [0.0, 0.0, 0.0, 1.0];
            for k in 0..3 {
                out[k] = opacity * src[k] + (1.0 - opacity) * under[k];
            }
            color.set(i, out);
        });
    }
}

/// Encodes the tile's colour into the target, and copies its depth (`depth`, else the raster's).
/// With `coverage_alpha`, `a` is a coverage fraction and alpha is blended with the
/// background's by it.
fn resolve(
    wk: &mut TileWorker,
    tt: &mut TileTarget<'_>,
    c: &TileCtx<'_>,
    depth: Option<&[f32]>,
    coverage_alpha: bool,
) {
    let size = c.grid.tile as usize;
    let bg = c.params.background;
    let enc = c.params.encoding;
    let [r, g, b, a] = &wk.color.planes;
    for (y, row) in tt.color.rows().enumerate() {
        let o = y * size;
        match enc {
            // 8 pixels at a time: the vector form of `Encoding::encode` (`encode_linear8`).
            Encoding::Linear => {
                let full = row.len() / 8 * 8;
                let (body, tail) = row.split_at_mut(full);
                for (k, px) in body.chunks_exact_mut(8).enumerate() {
                    let i = o + k * 8;
                    if let Ok(px) = <&mut [[u8; 4]; 8]>::try_from(px) {
                        *px = encode_linear8(
                            &r[i..i + 8],
                            &g[i..i + 8],
                            &b[i..i + 8],
                            &a[i..i + 8],
                            bg,
                        );
                    }
                }
                if !tail.is_empty() {
                    // The tile buffers are a multiple of 8 wide, so the last group is whole.
                    let i = o + full;
                    let v =
                        encode_linear8(&r[i..i + 8], &g[i..i + 8], &b[i..i + 8], &a[i..i + 8], bg);
                    for (px, v) in tail.iter_mut().zip(v) {
                        *px = v;
                    }
                }
            }
            enc => {
                for (x, px) in row.iter_mut().enumerate() {
                    let i = o + x;
                    *px = if a[i] > 0.0 {
                        [enc.encode(r[i]), enc.encode(g[i]), enc.encode(b[i]), 255]
                    } else {
                        bg
                    };
                }
            }
        }
    }
    if coverage_alpha && bg[3] != 255 {
        for (y, row) in tt.color.rows().enumerate() {
            for (x, px) in row.iter_mut().enumerate() {
                let cov = a[y * size + x].clamp(0.0, 1.0);
                if cov > 0.0 && cov < 1.0 {
                    px[3] = (cov * 255.0 + (1.0 - cov) * bg[3] as f32).round() as u8;
                }
            }
        }
    }
    resolve_depth(wk, tt, c, depth);
}

/// The depth part of [`resolve`]: the tile's depth (or `depth`, if given) into the target's
/// depth rows, if it has any.
fn resolve_depth(wk: &TileWorker, tt: &mut TileTarget<'_>, c: &TileCtx<'_>, depth: Option<&[f32]>) {
    let size = c.grid.tile as usize;
    if let Some(out) = tt.depth.as_mut() {
        let tile_depth: &[f32] = depth.unwrap_or(bytemuck::cast_slice(&wk.raster.depth));
        for (y, row) in out.rows().enumerate() {
            row.copy_from_slice(&tile_depth[y * size..y * size + row.len()]);
        }
    }
}

/// Primary rays of one tile into its raster buffers and g-buffer, through position `offset`
/// (in pixels from the top-left corner; `[0.5, 0.5]` is the centre) of every pixel. `view`
/// (tile-sized, or empty when not wanted) receives each ray's view depth, NaN for a miss.
#[allow(clippy::too_many_arguments)]
fn raycast_tile(
    wk: &mut TileWorker,
    rect: &TileRect,
    scene: &Scene,
    bvh: &Bvh,
    rays: &RayFrame,
    layout: GBufferLayout,
    offset: [f64; 2],
    view: &mut [f32],
) {
    wk.raster.clear();
    wk.gbuf.prepare(layout);
    let size = wk.raster.size();
    let (ox, oy) = (offset[0] - 0.5, offset[1] - 0.5);
    for y in 0..rect.h as usize {
        for x in 0..rect.w as usize {
            let (px, py) = (
                rect.x0 as f64 + x as f64 + ox,
                rect.y0 as f64 + y as f64 + oy,
            );
            let dir = rays.dir0 + rays.dx * px + rays.dy * py;
            // The ray is scaled so that t is the view depth: hits between near and far count.
            let hit = bvh.intersect(scene, rays.eye, dir, rays.near, rays.far);
            if let Some(v) = view.get_mut(y * size + x) {
                *v = hit.as_ref().map_or(f32::NAN, |h| h.t as f32);
            }
            if let Some(h) = hit {
                let z_ndc = -rays.p22 + rays.p32 / h.t;
                let depth = ((z_ndc * 0.5 + 0.5) as f32).clamp(0.0, 1.0);
                wk.raster.set(x, y, depth, h.src);
                wk.gbuf.write(
                    y * size + x,
                    scene,
                    h.src as usize,
                    h.bary.as_vec3(),
                    h.t as f32,
                );
            }
        }
    }
}

/// The camera in f64, as the ray caster needs it.
struct RayFrame {
    eye: glam::DVec3,
    dir0: glam::DVec3,
    dx: glam::DVec3,
    dy: glam::DVec3,
    near: f64,
    far: f64,
    p22: f64,
    p32: f64,
}

impl RayFrame {
    fn new(camera: &Camera, w: u32, h: u32) -> RayFrame {
        use glam::{DMat4, DVec3};
        let (eye, target, up) = (
            camera.eye.as_dvec3(),
            camera.target.as_dvec3(),
            camera.up.as_dvec3(),
        );
        let view = DMat4::look_at_rh(eye, target, up);
        let rot_t = glam::DMat3::from_mat4(view).transpose();
        let f = 1.0 / ((camera.fov_y_deg as f64).to_radians() * 0.5).tan();
        let aspect = w as f64 / h as f64;
        let (p00, p11) = (f / aspect, f);
        let (n, fa) = (camera.near as f64, camera.far as f64);
        // Pixel centre (px + 0.5, py + 0.5) -> ndc -> view ray (x / P00, y / P11, -1).
        let ray = |px: f64, py: f64| {
            let nx = (px + 0.5) * 2.0 / w as f64 - 1.0;
            let ny = 1.0 - (py + 0.5) * 2.0 / h as f64;
            rot_t * DVec3::new(nx / p00, ny / p11, -1.0)
        };
        let dir0 = ray(0.0, 0.0);
        RayFrame {
            eye,
            dir0,
            dx: ray(1.0, 0.0) - dir0,
            dy: ray(0.0, 1.0) - dir0,
            near: n,
            far: fa,
            p22: (fa + n) / (n - fa),
            p32: 2.0 * fa * n / (n - fa),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::binning::TriRef;
    use crate::demo::Lcg;
    use crate::scene::Material;
    use crate::simd::Simd;
    use glam::Vec3;

    #[test]
    fn automatic_tile_size_switches_at_one_and_a_half_and_four_triangles_per_32_pixel_tile() {
        // 1920 x 1080: 60 x 34 = 2,040 tiles of 32 pixels.
        assert_eq!(auto_tile_size(0, 1920, 1080), 32);
        assert_eq!(auto_tile_size(3_059, 1920, 1080), 32);
        assert_eq!(auto_tile_size(3_060, 1920, 1080), 48);
        assert_eq!(auto_tile_size(8_159, 1920, 1080), 48);
        assert_eq!(auto_tile_size(8_160, 1920, 1080), 64);
        assert_eq!(auto_tile_size(1_000_000, 1920, 1080), 64);
        // Partial tiles count as tiles; one 8 x 8 target is one tile.
        assert_eq!(auto_tile_size(1, 8, 8), 32);
        assert_eq!(auto_tile_size(2, 8, 8), 48);
        assert_eq!(auto_tile_size(3, 8, 8), 48);
        assert_eq!(auto_tile_size(4, 8, 8), 64);
        assert_eq!(auto_tile_size(usize::MAX, 8192, 8192), 64);
        let fixed = RenderOptions {
            tile_size: Some(16),
            ..RenderOptions::default()
        };
        assert_eq!(fixed.tile_for(0, 1920, 1080), 16);
        assert_eq!(RenderOptions::default().tile_for(8_160, 1920, 1080), 64);
    }

    /// Triangles of every kind the front end tells apart, shuffled, so that batches of eight
    /// mix them: sub-pixel, small, large (beyond `classify8`'s bounds), degenerate, crossing
    /// the near plane, outside, with a NaN corner or a bad index, transparent.
    fn mixed_scene(seed: u64) -> Scene {
        let mut rng = Lcg::new(seed);
        let mut r = || rng.next_f32();
        let mut positions = Vec::new();
        let mut triangles = Vec::new();
        for i in 0..3000 {
            let c = Vec3::new(r() * 4.0 - 2.0, r() * 3.0 - 1.5, r() * 4.0 - 3.0);
            let size = match i % 5 {
                0 => 0.0005,
                1 => 0.003,
                2 => 0.05,
                3 => 3.0,
                _ => 0.0,
            };
            let base = positions.len() as u32;
            for _ in 0..3 {
                let d = Vec3::new(r() - 0.5, r() - 0.5, r() - 0.5) * size;
                positions.push(if i % 97 == 0 { Vec3::NAN } else { c + d });
            }
            triangles.push([base, base + 1, base + 2]);
        }
        let mut s = Scene::from_triangles(positions, triangles).unwrap();
        // Indices past the vertices, which `Scene::validate` would refuse but a caller's
        // scene may hold: the front end drops them.
        for t in s.triangles.iter_mut().step_by(89) {
            t[2] = 1 << 30;
        }
        s.materials.push(Material {
            opacity: 0.5,
            ..Material::diffuse("glass", Vec3::ONE)
        });
        s.triangle_materials = (0..s.triangles.len() as u32)
            .map(|i| (i % 13 == 0) as u32)
            .collect();
        s
    }

    /// Every bin of every chunk, opaque and transparent, and the stored set-ups.
    type Binned = (
        Vec<Vec<TriRef>>,
        Vec<Vec<TriRef>>,
        Vec<TriSetup>,
        FrontStats,
    );

    fn binned(r: &mut Renderer, scene: &Scene, cam: &Camera, drop_uncovered: bool) -> Binned {
        let (grid, _, n, stats) = r.front(scene, cam, 320, 200, drop_uncovered, None).unwrap();
        let chunks = &r.chunks[..n];
        let bins = |f: &dyn Fn(&ChunkBins, usize) -> Vec<TriRef>| {
            (0..grid.count())
                .flat_map(|t| chunks.iter().map(move |c| f(c, t)))
                .collect()
        };
        (
            bins(&|c, t| c.bin(t).to_vec()),
            bins(&|c, t| c.transparent_bin(t).to_vec()),
            chunks.iter().flat_map(|c| c.tris.iter().copied()).collect(),
            stats.front,
        )
    }

    #[test]
    fn eight_at_a_time_bins_exactly_what_one_at_a_time_does() {
        let cam = Camera {
            eye: Vec3::new(0.0, 0.0, 1.0),
            target: Vec3::new(0.0, 0.0, -1.0),
            up: Vec3::Y,
            fov_y_deg: 60.0,
            near: 0.05,
            far: 10.0,
        };
        for seed in [1, 2] {
            let scene = mixed_scene(seed);
            for (simd, cull, samples, bits) in [
                (Simd::Auto, false, 1, 8),
                (Simd::Baseline, true, 1, 4),
                (Simd::Auto, false, 4, 8),
            ] {
                let mut r = Renderer::new(RenderOptions {
                    threads: 2,
                    simd,
                    cull_back_faces: cull,
                    samples,
                    subpixel_bits: bits,
                    ..RenderOptions::default()
                })
                .unwrap();
                for drop_uncovered in [true, false] {
                    r.batch_front = false;
                    let one = binned(&mut r, &scene, &cam, drop_uncovered);
                    r.batch_front = true;
                    let eight = binned(&mut r, &scene, &cam, drop_uncovered);
                    let st = &one.3;
                    let what = format!("seed {seed} {simd:?} cull {cull} samples {samples}");
                    assert_eq!(eight, one, "{what}");
                    // Every kind occurred, so every verdict was compared.
                    for (n, kind) in [
                        (st.setup, "set up"),
                        (st.no_samples, "empty"),
                        (st.clipped, "clipped"),
                        (st.invalid, "bad index"),
                        (st.nonfinite, "NaN"),
                        (st.degenerate, "degenerate"),
                        (st.culled_outside, "outside"),
                    ] {
                        assert!(n > 0, "no triangle {kind}: {st:?} ({what})");
                    }
                    if drop_uncovered && samples == 1 {
                        assert!(st.uncovered > 0, "{st:?} ({what})");
                    }
                    if cull {
                        assert!(st.backface > 0, "{st:?} ({what})");
                    }
                }
            }
        }
    }

    /// A frame with no corner outside a plane and no flagged material: the batch then skips
    /// the outcode and material tests, and still bins what one at a time does.
    #[test]
    fn eight_at_a_time_needs_no_outcode_or_material_test_where_the_frame_has_none() {
        let cam = Camera {
            eye: Vec3::ZERO,
            target: Vec3::new(0.0, 0.0, -1.0),
            up: Vec3::Y,
            fov_y_deg: 60.0,
            near: 0.05,
            far: 10.0,
        };
        let mut rng = Lcg::new(7);
        let mut r = || rng.next_f32();
        let (mut positions, mut triangles) = (Vec::new(), Vec::new());
        for i in 0..2000u32 {
            let c = Vec3::new(r() - 0.5, r() - 0.5, -2.0 - r());
            let size = [0.0005, 0.003, 0.05, 0.0][i as usize % 4];
            for _ in 0..3 {
                positions.push(c + Vec3::new(r() - 0.5, r() - 0.5, r() - 0.5) * size);
            }
            triangles.push([3 * i, 3 * i + 1, 3 * i + 2]);
        }
        let scene = Scene::from_triangles(positions, triangles).unwrap();
        let mut r = Renderer::new(RenderOptions {
            threads: 2,
            ..RenderOptions::default()
        })
        .unwrap();
        r.batch_front = false;
        let one = binned(&mut r, &scene, &cam, true);
        assert!(
            r.verts.outcode.iter().all(|&o| o == 0),
            "a corner lies outside"
        );
        r.batch_front = true;
        let eight = binned(&mut r, &scene, &cam, true);
        assert_eq!(eight, one);
        let st = &one.3;
        for (n, kind) in [
            (st.setup, "set up"),
            (st.uncovered, "uncovered"),
            (st.degenerate, "degenerate"),
        ] {
            assert!(n > 0, "no triangle {kind}: {st:?}");
        }
    }
}
