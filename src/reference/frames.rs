//! Frames made by the reference ray caster instead of the rasterizer: one primary ray per pixel
//! (or `n × n` stratified rays, the supersampled ground truth), shaded and resolved by the same
//! code as a rasterized frame, so that any difference is coverage or depth.

use crate::bins::grid::TileRect;
use crate::camera::Camera;
use crate::error::{invalid, Result};
use crate::front::viewport::Viewport;
use crate::options::Shading;
use crate::reference::coverage::count_coverage;
use crate::reference::coverage::mark_partial;
use crate::reference::raycast::Bvh;
use crate::renderer::assemble;
use crate::renderer::frame_tris;
use crate::renderer::queue::split_target;
use crate::renderer::validate_cheap;
use crate::renderer::Renderer;
use crate::scene::Scene;
use crate::stats::FrameStats;
use crate::target::Framebuffer;
use crate::target::Target;
use crate::tile::deferred_shade;
use crate::tile::gbuffer::layout::GBufferLayout;
use crate::tile::raster::TileRaster;
use crate::tile::resolve::accumulate;
use crate::tile::resolve::average;
use crate::tile::resolve::resolve;
use crate::tile::shade::ShadeParams;
use crate::tile::worker::TileCounters;
use crate::tile::worker::TileCtx;
use crate::tile::worker::TileWorker;
use rayon::prelude::*;
use std::time::Instant;

/// Primary rays of one tile into its raster buffers and g-buffer, through position `offset`
/// (in pixels from the top-left corner; `[0.5, 0.5]` is the centre) of every pixel. `view`
/// (tile-sized, or empty when not wanted) receives each ray's view depth, NaN for a miss.
#[allow(clippy::too_many_arguments)]
pub(crate) fn raycast_tile(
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
pub(crate) struct RayFrame {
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
    pub(crate) fn new(camera: &Camera, w: u32, h: u32) -> RayFrame {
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

/// The reference frames: the ray caster in place of the rasterizer, and the coverage the
/// exactness tests compare against.
impl Renderer {
    /// Renders with the reference ray caster instead of the rasterizer: one primary ray per
    /// pixel centre against `bvh` (built by [`Bvh::build`] for this scene), then the same
    /// g-buffer, deferred shading and resolve as [`Renderer::render_into`]. Depth is always
    /// stored as [`crate::DepthFormat::D32f`] window depth.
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
    /// surfaces there are closer in depth than its precision (the
    /// rasterizer's own edge functions decide which pixels those are). A mismatch against an exact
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
}
