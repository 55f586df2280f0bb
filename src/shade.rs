//! Stage 6, deferred shading per tile: Lambert and Blinn-Phong from an ambient term,
//! directional lights and point lights, read from the tile's g-buffer.
//!
//! Point lights are culled twice. Per frame, each light's bounding sphere is projected to a
//! conservative screen rectangle and the light is binned to the tiles under it (counting sort,
//! like triangles). Per tile, a binned light whose view-depth range `[d - r, d + r]` misses the
//! depth range of the tile's covered pixels is skipped. Neither test can drop a light that
//! reaches a pixel: the rectangle bounds the sphere's projection and the depth range bounds the
//! sphere.
//!
//! Colour: `emissive + albedo · (ambient + Σ diffuse) + specular · Σ highlights`, per pixel.

use crate::binning::{TileGrid, TileRect};
use crate::camera::Camera;
use crate::gbuffer::GBuffer;
use crate::raster::{TileRaster, NO_TRIANGLE};
use crate::scene::{Material, Scene};
use crate::texture::Encoding;
use glam::{Mat4, Vec3};

/// A point light as the shader needs it.
#[derive(Clone, Copy, Debug)]
struct PointView {
    /// Position relative to the eye, world axes.
    rel: Vec3,
    color: Vec3,
    radius: f32,
    /// View-axis distance of the centre.
    dist: f32,
}

/// Everything about the camera and lights that is the same for every tile of a frame.
#[derive(Debug, Default)]
pub struct FrameLights {
    points: Vec<PointView>,
    start: Vec<u32>,
    list: Vec<u32>,
    pairs: Vec<(u32, u32)>,
    /// World direction of the ray through pixel (0, 0)'s centre, scaled to view depth 1.
    dir0: Vec3,
    /// Change of that direction per pixel in x.
    dir_dx: Vec3,
    /// Change per pixel in y.
    dir_dy: Vec3,
}

impl FrameLights {
    /// Prepares the point lights and the per-pixel view rays for a frame.
    pub fn prepare(&mut self, scene: &Scene, camera: &Camera, grid: &TileGrid) {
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
            if dist + radius < camera.near || dist - radius > camera.far {
                continue;
            }
            let idx = self.points.len() as u32;
            self.points.push(PointView {
                rel,
                color: l.color * l.intensity,
                radius,
                dist,
            });
            // Screen rectangle of the sphere: the projected corners of its view-space box, or
            // the whole screen when the box reaches the near plane.
            let (mut x0, mut y0, mut x1, mut y1) = (0.0f32, 0.0f32, w, h);
            if dist - radius > camera.near {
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
        let n = grid.count();
        self.start.clear();
        self.start.resize(n + 1, 0);
        for &(t, _) in &self.pairs {
            self.start[t as usize + 1] += 1;
        }
        for i in 0..n {
            self.start[i + 1] += self.start[i];
        }
        self.list.clear();
        self.list.resize(self.pairs.len(), 0);
        let mut fill = self.start[..n].to_vec();
        for &(t, l) in &self.pairs {
            self.list[fill[t as usize] as usize] = l;
            fill[t as usize] += 1;
        }
    }

    /// Point lights binned to a tile (before its depth test).
    pub fn binned(&self, tile: usize) -> usize {
        (self.start[tile + 1] - self.start[tile]) as usize
    }
}

/// Per-frame constants of the shader.
pub struct ShadeParams<'a> {
    /// The scene (materials, lights).
    pub scene: &'a Scene,
    /// Output transfer function.
    pub encoding: Encoding,
    /// Colour of pixels no triangle covers.
    pub background: [u8; 4],
}

/// Shades one tile into `out` (`size × size` RGBA8, row-major); returns the number of point
/// lights that survived the tile's depth-range test.
#[allow(clippy::too_many_arguments)]
pub fn shade_tile(
    p: &ShadeParams<'_>,
    lights: &FrameLights,
    tile: usize,
    rect: &TileRect,
    raster: &TileRaster,
    g: &GBuffer,
    size: usize,
    active: &mut Vec<u32>,
    out: &mut [[u8; 4]],
) -> usize {
    let layout = g.layout;
    let scene = p.scene;
    // Tile depth range from the g-buffer's view depth (only present when point lights exist).
    active.clear();
    if layout.view_depth && !lights.points.is_empty() {
        let (mut lo, mut hi) = (f32::MAX, f32::MIN);
        for y in 0..rect.h as usize {
            for x in 0..rect.w as usize {
                if raster.vis_at(x, y) != NO_TRIANGLE {
                    let d = g.view_depth[y * size + x];
                    lo = lo.min(d);
                    hi = hi.max(d);
                }
            }
        }
        let range = &lights.list[lights.start[tile] as usize..lights.start[tile + 1] as usize];
        for &l in range {
            let pl = &lights.points[l as usize];
            if pl.dist + pl.radius >= lo && pl.dist - pl.radius <= hi {
                active.push(l);
            }
        }
    }
    let default_mat = &scene.materials[0];
    let amb = scene.lights.ambient;
    for y in 0..rect.h as usize {
        for x in 0..rect.w as usize {
            let o = &mut out[y * size + x];
            if raster.vis_at(x, y) == NO_TRIANGLE {
                *o = p.background;
                continue;
            }
            let i = y * size + x;
            let n = Vec3::new(g.normal[0][i], g.normal[1][i], g.normal[2][i]);
            let mat: &Material = if layout.material {
                &scene.materials[g.material[i] as usize]
            } else {
                default_mat
            };
            let albedo = if layout.albedo {
                Vec3::new(g.albedo[0][i], g.albedo[1][i], g.albedo[2][i])
            } else {
                mat.diffuse
            };
            let mut diffuse = amb;
            let mut spec = Vec3::ZERO;
            let has_spec = mat.specular.max_element() > 0.0;
            let (pos, view) = if layout.view_depth {
                let (px, py) = ((rect.x0 as usize + x) as f32, (rect.y0 as usize + y) as f32);
                let pos = (lights.dir0 + lights.dir_dx * px + lights.dir_dy * py) * g.view_depth[i];
                (pos, (-pos).normalize_or_zero())
            } else {
                (Vec3::ZERO, Vec3::ZERO)
            };
            for d in &scene.lights.directional {
                let ndl = n.dot(d.direction).max(0.0);
                diffuse += d.color * ndl;
                if has_spec && ndl > 0.0 {
                    let hv = (d.direction + view).normalize_or_zero();
                    spec += d.color * n.dot(hv).max(0.0).powf(mat.shininess);
                }
            }
            for &l in active.iter() {
                let pl = &lights.points[l as usize];
                let lv = pl.rel - pos;
                let d2 = lv.length_squared();
                let r2 = pl.radius * pl.radius;
                if d2 >= r2 {
                    continue;
                }
                let d2c = d2.max(r2 * 1e-6);
                let ldir = lv * d2c.sqrt().recip();
                let ndl = n.dot(ldir);
                if ndl <= 0.0 {
                    continue;
                }
                let f = d2 / r2;
                let win = (1.0 - f * f) * (1.0 - f * f);
                let e = pl.color * (win / d2c);
                diffuse += e * ndl;
                if has_spec {
                    let hv = (ldir + view).normalize_or_zero();
                    spec += e * n.dot(hv).max(0.0).powf(mat.shininess);
                }
            }
            let c = mat.emissive + albedo * diffuse + mat.specular * spec;
            *o = [
                p.encoding.encode(c.x),
                p.encoding.encode(c.y),
                p.encoding.encode(c.z),
                255,
            ];
        }
    }
    active.len()
}
