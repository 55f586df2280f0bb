//! Point-light culling: [`FrameLights`] bins each light's conservative screen rectangle to the
//! tiles under it once per frame; [`TileLights`] keeps, per tile, the binned lights whose
//! view-depth range meets the tile's covered depth range, optionally sliced by depth.

use glam::{Mat4, Vec3};

use crate::bins::grid::TileGrid;
use crate::camera::Camera;
use crate::scene::Scene;

/// A point light as the shader needs it.
#[derive(Clone, Copy, Debug)]
pub(crate) struct PointView {
    /// Position relative to the eye, world axes.
    pub(crate) rel: Vec3,
    pub(crate) color: Vec3,
    pub(crate) radius: f32,
    /// View-axis distance of the centre.
    dist: f32,
}

/// Everything about the camera and lights that is the same for every tile of a frame.
#[derive(Debug, Default)]
pub struct FrameLights {
    pub(crate) points: Vec<PointView>,
    start: Vec<u32>,
    list: Vec<u32>,
    pairs: Vec<(u32, u32)>,
    /// World direction of the ray through pixel (0, 0)'s centre, scaled to view depth 1.
    pub(crate) dir0: Vec3,
    /// Change of that direction per pixel in x.
    pub(crate) dir_dx: Vec3,
    /// Change per pixel in y.
    pub(crate) dir_dy: Vec3,
    cull: bool,
}

impl FrameLights {
    /// Prepares the point lights and the per-pixel view rays for a frame. Without `cull`, every
    /// light is binned to every tile (and the per-tile depth test is skipped too).
    pub fn prepare(&mut self, scene: &Scene, camera: &Camera, grid: &TileGrid, cull: bool) {
        self.cull = cull;
        let (w, h) = (grid.width as f32, grid.height as f32);
        let aspect = w / h;
        let proj = camera.projection(aspect);
        let view = camera.view();
        let rot_inv = Mat4::from_mat3(glam::Mat3::from_mat4(view).transpose());
        let (p00, p11) = (proj.x_axis.x, proj.y_axis.y);
        // ndc_x = (px + 0.5) * 2/W - 1, ndc_y = 1 - (py + 0.5) * 2/H; view ray (x/P00, y/P11, -1).
        let ray = |px: f32, py: f32| {
            let nx = (px + 0.5) * 2.0 / w - 1.0;
            let ny = 1.0 - (py + 0.5) * 2.0 / h;
            rot_inv.transform_vector3(Vec3::new(nx / p00, ny / p11, -1.0))
        };
        self.dir0 = ray(0.0, 0.0);
        self.dir_dx = ray(1.0, 0.0) - self.dir0;
        self.dir_dy = ray(0.0, 1.0) - self.dir0;

        self.points.clear();
        self.pairs.clear();
        for l in &scene.lights.points {
            let radius = l.radius;
            if !(radius > 0.0 && radius.is_finite() && l.position.is_finite() && l.intensity > 0.0)
            {
                continue;
            }
            let rel = l.position - camera.eye;
            let cv = view.transform_vector3(rel);
            let dist = -cv.z;
            let cull_r = radius * (1.0 + CULL_MARGIN);
            if cull && (dist + cull_r < camera.near || dist - cull_r > camera.far) {
                continue;
            }
            let idx = self.points.len() as u32;
            self.points.push(PointView {
                rel,
                color: l.color * l.intensity,
                radius,
                dist,
            });
            // Cull with the margin (see `CULL_MARGIN`).
            let radius = cull_r;
            // Screen rectangle of the sphere: the projected corners of its view-space box, or
            // the whole screen when the box reaches the near plane.
            let (mut x0, mut y0, mut x1, mut y1) = (0.0f32, 0.0f32, w, h);
            if cull && dist - radius > camera.near {
                let (mut nx0, mut ny0, mut nx1, mut ny1) = (f32::MAX, f32::MAX, f32::MIN, f32::MIN);
                for c in 0..8 {
                    let o = Vec3::new(
                        if c & 1 == 0 { -radius } else { radius },
                        if c & 2 == 0 { -radius } else { radius },
                        if c & 4 == 0 { -radius } else { radius },
                    );
                    let p = cv + o;
                    let nx = p00 * p.x / -p.z;
                    let ny = p11 * p.y / -p.z;
                    nx0 = nx0.min(nx);
                    nx1 = nx1.max(nx);
                    ny0 = ny0.min(ny);
                    ny1 = ny1.max(ny);
                }
                x0 = ((nx0 + 1.0) * 0.5 * w).floor().max(0.0);
                x1 = ((nx1 + 1.0) * 0.5 * w).ceil().min(w);
                y0 = ((1.0 - ny1) * 0.5 * h).floor().max(0.0);
                y1 = ((1.0 - ny0) * 0.5 * h).ceil().min(h);
                if x0 >= x1 || y0 >= y1 {
                    continue;
                }
            }
            let t = grid.tile as f32;
            let tx0 = (x0 / t) as u32;
            let ty0 = (y0 / t) as u32;
            let tx1 = ((x1 / t).ceil() as u32).min(grid.tiles_x);
            let ty1 = ((y1 / t).ceil() as u32).min(grid.tiles_y);
            for ty in ty0..ty1 {
                for tx in tx0..tx1 {
                    self.pairs.push((ty * grid.tiles_x + tx, idx));
                }
            }
        }
        crate::bins::grid::counting_sort(
            &self.pairs,
            grid.count(),
            &mut self.start,
            &mut self.list,
        );
    }

    /// Whether any point light survived the frame's culling.
    pub fn has_points(&self) -> bool {
        !self.points.is_empty()
    }

    /// (Tile, point light) pairs binned, over all tiles: the sum of [`FrameLights::binned`].
    pub fn pairs(&self) -> usize {
        self.list.len()
    }

    #[cfg(test)]
    /// Point lights binned to a tile (before its depth test).
    pub fn binned(&self, tile: usize) -> usize {
        (self.start[tile + 1] - self.start[tile]) as usize
    }
}

/// Culling margin: a light is dropped only when it misses by more than this fraction of its
/// radius, so a dropped light would also have failed the per-pixel `d² < r²` test in floating
/// point; culled and unculled shading then add the same terms in the same order.
pub(crate) const CULL_MARGIN: f32 = 1e-4;

/// Depth slices of a tile's light lists are used when its depth range spans more than this
/// factor (clustered shading).
pub(crate) const CLUSTER_RATIO: f32 = 1.5;
/// Most depth slices per tile.
pub(crate) const MAX_SLICES: usize = 16;

/// The point lights of one tile, optionally split into depth slices (clusters), every list in
/// ascending light order.
#[derive(Debug, Default)]
pub struct TileLights {
    lists: Vec<u32>,
    start: Vec<u32>,
    lo: f32,
    log_lo: f32,
    inv_log_step: f32,
    slices: usize,
}

impl TileLights {
    /// Lights binned to `tile` whose sphere reaches the view-depth range `[lo, hi]`, split into
    /// depth slices when the range is wide. With `lo > hi` (nothing covered) the lists are empty.
    pub fn build(&mut self, lights: &FrameLights, tile: usize, lo: f32, hi: f32, cluster: bool) {
        self.lists.clear();
        self.start.clear();
        self.slices = 1;
        self.lo = lo;
        self.log_lo = 0.0;
        self.inv_log_step = 0.0;
        let range = &lights.list[lights.start[tile] as usize..lights.start[tile + 1] as usize];
        let reaches = |pl: &PointView, a: f32, b: f32| {
            let r = pl.radius * (1.0 + CULL_MARGIN);
            pl.dist + r >= a && pl.dist - r <= b
        };
        if !lights.cull {
            self.lists.extend_from_slice(range);
            self.start.extend([0, range.len() as u32]);
            return;
        }
        if lo > hi || lo.is_nan() || hi.is_nan() {
            self.start.extend([0, 0]);
            return;
        }
        let wide = cluster && lo > 0.0 && hi / lo > CLUSTER_RATIO && range.len() > 8;
        if wide {
            let ratio = (hi / lo).ln();
            self.slices = ((ratio / CLUSTER_RATIO.ln()).ceil() as usize).clamp(2, MAX_SLICES);
            self.log_lo = lo.ln();
            self.inv_log_step = self.slices as f32 / ratio;
        }
        self.start.push(0);
        for k in 0..self.slices {
            let (a, b) = if self.slices == 1 {
                (lo, hi)
            } else {
                // Slice k covers [lo·q^k, lo·q^(k+1)], widened by a hair against rounding.
                let step = 1.0 / self.inv_log_step;
                (
                    (self.log_lo + step * k as f32).exp() * (1.0 - 1e-5),
                    (self.log_lo + step * (k + 1) as f32).exp() * (1.0 + 1e-5),
                )
            };
            for &l in range {
                if reaches(&lights.points[l as usize], a, b) {
                    self.lists.push(l);
                }
            }
            self.start.push(self.lists.len() as u32);
        }
    }

    /// The lights for a pixel at view depth `w`.
    #[inline]
    pub fn for_depth(&self, w: f32) -> &[u32] {
        let k = if self.slices <= 1 {
            0
        } else {
            (((w.ln() - self.log_lo) * self.inv_log_step) as usize).min(self.slices - 1)
        };
        &self.lists[self.start[k] as usize..self.start[k + 1] as usize]
    }

    /// Lights in all slices together (a light in several slices counts several times).
    pub fn total(&self) -> usize {
        self.lists.len()
    }
}
