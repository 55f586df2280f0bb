//! The renderer: runs the stages in order over a frame and owns every buffer they reuse.
//!
//! ```text
//! Scene ──vertex──▶ Vertices ──clip+setup (per chunk, parallel)──▶ ChunkBins
//!       ──per tile (parallel): raster ▶ TileRaster ▶ gbuffer ▶ GBuffer ▶ shade ▶ colour ▶ resolve──▶ Target
//! ```
//!
//! Output never depends on the thread count or the tile size: every per-pixel value is a function
//! of the pixel's position and the triangles binned to it, visited in submission order.

pub(crate) mod queue;
pub(crate) mod team;

use std::time::{Duration, Instant};

use crate::bins::chunk::ChunkBins;
use crate::bins::grid::TileGrid;
use crate::camera::Camera;
use crate::error::{invalid, Error, Result};
use crate::front::drive::{front_end, FrontParams, CHUNKS_PER_THREAD, MIN_CHUNK_INPUT};
use crate::front::setup::{FLAG_ALPHA_TEST, FLAG_TRANSPARENT};
use crate::front::vertex::Vertices;
use crate::front::viewport::Viewport;
use crate::limits;
use crate::options::{RenderOptions, Shading};
use crate::renderer::queue::TileQueue;
use crate::renderer::team::{team_items, tiles_per_job, Team};
use crate::scene::Scene;
use crate::stats::FrameStats;
use crate::target::{Framebuffer, Target};
use crate::tile::fetch::FrameTris;
use crate::tile::gbuffer::layout::{GBufferLayout, DEPTH_AND_VISIBILITY};
use crate::tile::run_tile;
use crate::tile::shade::flat::{flat_frame, FlatColors};
use crate::tile::shade::lights::FrameLights;
use crate::tile::shade::ShadeParams;
use crate::tile::worker::{TileCounters, TileCtx, TileWorker};

/// Renders scenes; keeps its thread pool and buffers across frames.
pub struct Renderer {
    pub(crate) opts: RenderOptions,
    pub(crate) pool: std::sync::Arc<rayon::ThreadPool>,
    pub(crate) verts: Vertices,
    pub(crate) chunks: Vec<ChunkBins>,
    pub(crate) lights: FrameLights,
    workers: Workers,
    /// The stages' per-thread runs of their items ([`TileQueue`], `team_items`), one per pool
    /// thread.
    shares: Vec<crate::renderer::queue::Share>,
    /// Per-material set-up flags of the current frame (kept for its allocation).
    mat_flags: Vec<u32>,
    /// [`FrontParams::batch`]: off only in a test, to compare.
    pub(crate) batch_front: bool,
}

/// The tile phase's scratch, one per member of the team ([`Team`]), kept across frames so a
/// steady stream of frames allocates none. A member holds its own slot's lock for the whole
/// tile phase, so the lock is never contended nor re-entered.
///
/// Not locked per tile: the unlock is a full fence that waits for the tile's stores to the
/// target to drain, where they could otherwise overlap the next tile's work; in a small scene,
/// whose tiles are quick, those waits are a visible share of the frame.
///
/// A slot keeps workers for three tile sizes, so frames that alternate between the automatic
/// choice's sizes (sparse, middling and dense scenes on one renderer) allocate none either.
pub(crate) struct Workers {
    slots: Vec<std::sync::Mutex<[Option<TileWorker>; WORKER_SIZES]>>,
}

/// Tile sizes a worker slot keeps a worker for: the automatic choice's three.
pub(crate) const WORKER_SIZES: usize = 3;

/// A team member's locked worker slot.
pub(crate) type WorkerSlot<'a> = std::sync::MutexGuard<'a, [Option<TileWorker>; WORKER_SIZES]>;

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

impl Renderer {
    /// A renderer with its own thread pool.
    pub fn new(opts: RenderOptions) -> Result<Renderer> {
        opts.validate()?;
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(opts.threads)
            .thread_name(|i| format!("tegula-{i}"))
            .build()
            .map_err(|e| Error::Internal(format!("thread pool: {e}")))?;
        // Every pool thread has started (and made its own allocations: its stack, its work
        // queue) before the renderer is handed out, so the first frames neither wait for a
        // thread to start nor see it allocate, however late a loaded machine schedules it.
        pool.broadcast(|_| ());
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

    /// Renders into caller-owned buffers: RGBA8 colour, row 0 at the top, and optional window
    /// depth, each `width * height` long ([`Target::new`] checks).
    ///
    /// ```
    /// use tegula::glam::Vec3;
    /// use tegula::{Camera, RenderOptions, Renderer, Scene, Target};
    ///
    /// let scene = Scene::from_triangles(
    ///     vec![Vec3::new(-1.0, -1.0, 0.0), Vec3::new(1.0, -1.0, 0.0), Vec3::new(0.0, 1.0, 0.0)],
    ///     vec![[0, 1, 2]],
    /// )?;
    /// let camera = Camera::frame(&scene.bounds.unwrap(), None, None)?;
    /// let (w, h) = (64, 48);
    /// let mut color = vec![[0u8; 4]; w * h];
    /// let mut depth = vec![0.0f32; w * h];
    /// let mut renderer = Renderer::new(RenderOptions::default())?;
    /// let target = Target::new(w as u32, h as u32, &mut color, Some(&mut depth))?;
    /// renderer.render_into(&scene, &camera, target)?;
    /// // The centre is covered (nearer than the far plane), the corner is background.
    /// assert!(depth[h / 2 * w + w / 2] < 1.0);
    /// assert_eq!((color[0], depth[0]), ([0, 0, 0, 255], 1.0));
    /// # Ok::<(), tegula::Error>(())
    /// ```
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

    /// Vertex phase and front end (clip, set-up, binning) into `self.chunks`; `drop_uncovered`
    /// drops the tiny triangles that cover no sample (see [`FrontParams`]).
    pub(crate) fn front(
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
        let batch = crate::front::vertex::BATCH.max(np.div_ceil(limits::MAX_CHUNKS));
        let batches = crate::front::vertex::batches(&scene.positions, &mut self.verts, batch);
        let (level, eye) = (self.opts.simd.level(), camera.eye);
        let threads = self.pool.current_num_threads().max(1);
        team_items(&self.pool, &mut self.shares, batches, &|_, b| {
            crate::front::vertex::transform_batch_at(level, b, eye, &m, &vp)
        });
        let t1 = Instant::now();
        stats.vertex_time = t1 - t0;

        // Contiguous chunks of the input, in parallel; bins are read back in chunk order.
        let n = scene.triangles.len();
        let target_chunks = (CHUNKS_PER_THREAD * threads).min(limits::MAX_CHUNKS);
        // At least one chunk per thread, even for a small scene: the front end's time is
        // then shared, and the workers wake while it runs rather than when the tiles are
        // ready.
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
pub(crate) fn frame_tris<'a>(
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
pub(crate) fn assemble<T: Copy>(grid: &TileGrid, tiles: &[Vec<T>], fill: T) -> Vec<T> {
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
pub(crate) fn validate_cheap(scene: &Scene) -> Result<()> {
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
