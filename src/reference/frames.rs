//! TODO doc: reference::frames

use crate::bins::grid::TileRect;
use crate::camera::Camera;
use crate::reference::raycast::Bvh;
use crate::scene::Scene;
use crate::tile::gbuffer::layout::GBufferLayout;
use crate::tile::worker::TileWorker;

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
