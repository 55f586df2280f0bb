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

use crate::binning::FrameTris;
use crate::binning::{TileGrid, TileRect};
use crate::camera::Camera;
use crate::gbuffer::{
    normalize_or_zero8, normals_to, GBuffer, GBufferLayout, NormalCache, NormalSink,
};
use crate::raster::{TileRaster, NO_TRIANGLE};
use crate::scene::{Material, Normals, Scene};
use crate::simd::{F8, I8};
use crate::target::TileWindow;
use crate::texture::{encode8, encode8_grey, encode8_linear, pixels8, Encoding};
use glam::{Mat4, Vec3};

/// A tile's linear colour, one plane per channel (SoA, so shading and resolve run 8 pixels at a
/// time); `a` is 1 where something was drawn and 0 where the background shows.
#[derive(Clone, Debug, Default)]
pub struct TileColor {
    /// Red, green, blue and coverage planes, `size × size` each, row-major.
    pub planes: [Vec<f32>; 4],
}

impl TileColor {
    /// Planes for tiles of `size` pixels.
    pub fn new(size: usize) -> TileColor {
        TileColor {
            planes: std::array::from_fn(|_| vec![0.0; size * size]),
        }
    }
    /// Clears to "nothing drawn".
    pub fn clear(&mut self) {
        for p in &mut self.planes {
            p.fill(0.0);
        }
    }
    /// Pixel `i` as `[r, g, b, covered]`.
    #[inline]
    pub fn get(&self, i: usize) -> [f32; 4] {
        [
            self.planes[0][i],
            self.planes[1][i],
            self.planes[2][i],
            self.planes[3][i],
        ]
    }
    /// Sets pixel `i`.
    #[inline]
    pub fn set(&mut self, i: usize, v: [f32; 4]) {
        for (p, v) in self.planes.iter_mut().zip(v) {
            p[i] = v;
        }
    }
}

/// Writes 8 consecutive values as one store (a slice `copy_from_slice` of this size becomes a
/// `memmove` call).
#[inline(always)]
pub fn store8(v: &mut [f32], i: usize, x: [f32; 8]) {
    if let Some(d) = v
        .get_mut(i..i + 8)
        .and_then(|s| <&mut [f32; 8]>::try_from(s).ok())
    {
        *d = x;
    }
}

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
        crate::binning::counting_sort(&self.pairs, grid.count(), &mut self.start, &mut self.list);
    }

    /// Whether any point light survived the frame's culling.
    pub fn has_points(&self) -> bool {
        !self.points.is_empty()
    }

    /// (Tile, point light) pairs binned, over all tiles: the sum of [`FrameLights::binned`].
    pub fn pairs(&self) -> usize {
        self.list.len()
    }

    /// Point lights binned to a tile (before its depth test).
    pub fn binned(&self, tile: usize) -> usize {
        (self.start[tile + 1] - self.start[tile]) as usize
    }
}

/// Per-frame constants of the shader.
#[derive(Clone, Copy)]
pub struct ShadeParams<'a> {
    /// The scene (materials, lights).
    pub scene: &'a Scene,
    /// Output transfer function.
    pub encoding: Encoding,
    /// Colour of pixels no triangle covers.
    pub background: [u8; 4],
    /// No material has a specular term (tiles without point lights can then use the 8-wide
    /// directional shader).
    pub specular_free: bool,
    /// Some material emits: the directional shader then adds each pixel's material emission.
    pub emissive: bool,
}

impl<'a> ShadeParams<'a> {
    /// The parameters of a frame.
    pub fn new(scene: &'a Scene, encoding: Encoding, background: [u8; 4]) -> ShadeParams<'a> {
        ShadeParams {
            scene,
            encoding,
            background,
            specular_free: scene.materials.iter().all(|m| m.specular == Vec3::ZERO),
            emissive: scene.materials.iter().any(|m| m.emissive != Vec3::ZERO),
        }
    }
}

/// What the shader needs of one surface point: a g-buffer texel, or a fragment in the forward
/// path.
#[derive(Clone, Copy, Debug)]
pub struct Sample {
    /// Unit normal, world space (zero if degenerate).
    pub normal: Vec3,
    /// Linear albedo.
    pub albedo: Vec3,
    /// Material index.
    pub material: u32,
    /// View depth `w` (only meaningful when positions are needed).
    pub view_depth: f32,
}

/// Culling margin: a light is dropped only when it misses by more than this fraction of its
/// radius, so a dropped light would also have failed the per-pixel `d² < r²` test in floating
/// point; culled and unculled shading then add the same terms in the same order.
const CULL_MARGIN: f32 = 1e-4;

/// Depth slices of a tile's light lists are used when its depth range spans more than this
/// factor (clustered shading).
const CLUSTER_RATIO: f32 = 1.5;
/// Most depth slices per tile.
const MAX_SLICES: usize = 16;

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

/// Shades one surface point at pixel `(px, py)` with the given point lights: linear colour.
#[inline]
pub fn shade_sample(
    scene: &Scene,
    lights: &FrameLights,
    list: &[u32],
    s: &Sample,
    px: f32,
    py: f32,
    positions: bool,
) -> Vec3 {
    let mat: &Material = &scene.materials[s.material as usize];
    let n = s.normal;
    let mut diffuse = scene.lights.ambient;
    let mut spec = Vec3::ZERO;
    let has_spec = mat.specular.max_element() > 0.0;
    let (pos, view) = if positions {
        let pos = (lights.dir0 + lights.dir_dx * px + lights.dir_dy * py) * s.view_depth;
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
    for &l in list {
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
    mat.emissive + s.albedo * diffuse + mat.specular * spec
}

/// View-depth range `[lo, hi]` of the tile's covered pixels (`lo > hi` when none).
pub fn tile_depth_range(
    rect: &TileRect,
    raster: &TileRaster,
    g: &GBuffer,
    size: usize,
) -> (f32, f32) {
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
    (lo, hi)
}

/// Deferred shading of one tile from its g-buffer into `out` (`size × size` linear RGB, alpha 1
/// where covered, 0 where background).
#[allow(clippy::too_many_arguments)]
pub fn shade_tile(
    p: &ShadeParams<'_>,
    lights: &FrameLights,
    tl: &TileLights,
    rect: &TileRect,
    raster: &TileRaster,
    g: &GBuffer,
    size: usize,
    out: &mut TileColor,
) {
    let layout = g.layout;
    let scene = p.scene;
    let all: &[u32] = &[];
    if tl.total() == 0 && p.specular_free {
        shade_tile_directional(p, rect, raster, g, size, out);
        return;
    }
    for y in 0..rect.h as usize {
        for x in 0..rect.w as usize {
            let i = y * size + x;
            if raster.vis_at(x, y) == NO_TRIANGLE {
                out.set(i, [0.0; 4]);
                continue;
            }
            let material = if layout.material {
                g.material[i] as u32
            } else {
                0
            };
            let albedo = if layout.albedo {
                Vec3::new(g.albedo[0][i], g.albedo[1][i], g.albedo[2][i])
            } else {
                scene.materials[material as usize].diffuse
            };
            let s = Sample {
                normal: Vec3::new(g.normal[0][i], g.normal[1][i], g.normal[2][i]),
                albedo,
                material,
                view_depth: if layout.view_depth {
                    g.view_depth[i]
                } else {
                    0.0
                },
            };
            let list = if layout.view_depth {
                tl.for_depth(s.view_depth)
            } else {
                all
            };
            let (px, py) = ((rect.x0 as usize + x) as f32, (rect.y0 as usize + y) as f32);
            let c = shade_sample(scene, lights, list, &s, px, py, layout.view_depth);
            out.set(i, [c.x, c.y, c.z, 1.0]);
        }
    }
}

/// [`shade_tile`] for tiles lit only by the ambient term and directional lights, with no
/// specular material: 8 pixels at a time. The operations are [`shade_sample`]'s, in its order,
/// so the result is the same to the bit (forward shading, which uses the scalar code, must
/// match).
#[inline(always)]
fn shade_tile_directional(
    p: &ShadeParams<'_>,
    rect: &TileRect,
    raster: &TileRaster,
    g: &GBuffer,
    size: usize,
    out: &mut TileColor,
) {
    directional_groups::<wide::f32x8>(p, rect, raster, g, size, &mut PlaneSink { out, size });
}

/// What [`directional_groups`] hands each 8-pixel group (row `y`, group `gx`) to: `None`
/// where the whole group is background, else the lit linear colour and the lane mask of
/// covered pixels (background lanes hold garbage). A trait with `#[inline(always)]` methods
/// rather than a closure, so the AVX2 instance stays inlined into its entry point.
trait GroupSink<F: F8> {
    fn group(&mut self, y: usize, gx: usize, lit: Option<([F; 3], F::I)>);
}

/// Into the tile's colour planes (coverage in the fourth).
struct PlaneSink<'a> {
    out: &'a mut TileColor,
    size: usize,
}

impl<F: F8> GroupSink<F> for PlaneSink<'_> {
    #[inline(always)]
    fn group(&mut self, y: usize, gx: usize, lit: Option<([F; 3], F::I)>) {
        let i = y * self.size + gx * 8;
        match lit {
            None => {
                for p in &mut self.out.planes {
                    store8(p, i, [0.0; 8]);
                }
            }
            Some((rgb, covered)) => {
                // Background lanes: colour 0, coverage 0.
                let keep = covered.to_bits();
                let [p0, p1, p2, p3] = &mut self.out.planes;
                store8(p0, i, (rgb[0] & keep).to_array());
                store8(p1, i, (rgb[1] & keep).to_array());
                store8(p2, i, (rgb[2] & keep).to_array());
                store8(p3, i, (F::splat(1.0) & keep).to_array());
            }
        }
    }
}

/// Encoded into the tile's target rows.
struct TargetSink<'a, 'b> {
    rows: &'a mut TileWindow<'b, [u8; 4]>,
    enc: Encoding,
    bg: [u8; 4],
}

impl<F: F8> GroupSink<F> for TargetSink<'_, '_> {
    #[inline(always)]
    fn group(&mut self, y: usize, gx: usize, lit: Option<([F; 3], F::I)>) {
        let Some(row) = self.rows.get_mut(y) else {
            return;
        };
        let px = match lit {
            None => [self.bg; 8],
            Some((rgb, covered)) => encode8(self.enc, rgb, covered, self.bg),
        };
        put_pixels(row, gx, px);
    }
}

/// Writes group `gx` (pixels `8·gx ..`) of a target row.
#[inline(always)]
fn put_pixels(row: &mut [[u8; 4]], gx: usize, px: [[u8; 4]; 8]) {
    let x0 = gx * 8;
    // A whole group as one fixed-size store (a slice copy of run-time length is a memcpy
    // call per group); the right edge of the image takes what fits.
    if let Some(dst) = row
        .get_mut(x0..x0 + 8)
        .and_then(|d| <&mut [[u8; 4]; 8]>::try_from(d).ok())
    {
        *dst = px;
    } else if let Some(dst) = row.get_mut(x0..) {
        let n = dst.len().min(8);
        dst[..n].copy_from_slice(&px[..n]);
    }
}

/// Whether every tile that [`flat_direct`] lets shade through [`FlatColors`] will, whatever
/// light culling keeps: `flat_direct` with no point light in the scene at all. The front end
/// then computes the colours of the triangles it bins by reference, eight per shader call.
pub(crate) fn flat_frame(p: &ShadeParams<'_>, layout: GBufferLayout) -> bool {
    flat_unlit(p, layout) && p.scene.lights.points.is_empty()
}

/// Flat normals, no per-pixel albedo (no texture) and no specular material: each triangle has
/// one colour wherever the directional lights alone light it.
fn flat_unlit(p: &ShadeParams<'_>, layout: GBufferLayout) -> bool {
    matches!(p.scene.normals, Normals::PerTriangle(_)) && !layout.albedo && p.specular_free
}

/// Whether [`FlatColors`] may shade a frame's tiles: flat normals, no per-pixel
/// albedo (no texture), no point light and no specular material, so [`directional_groups`]
/// would give every pixel of a triangle the same colour.
pub(crate) fn flat_direct(
    p: &ShadeParams<'_>,
    lights: &FrameLights,
    layout: GBufferLayout,
) -> bool {
    flat_unlit(p, layout) && !lights.has_points()
}

/// The encoded colours of a frame's flat-shaded triangles where [`flat_direct`] holds: what
/// the rasterizer writes into a tile's visibility buffer in place of their ids, so that the
/// tile's resolve is a copy ([`flat_values_to_target`]).
#[derive(Clone, Copy)]
pub(crate) struct FlatColors<'a> {
    p: ShadeParams<'a>,
    layout: GBufferLayout,
}

impl<'a> FlatColors<'a> {
    /// The colours of the frame shaded with `p` and `layout`.
    pub fn new(p: ShadeParams<'a>, layout: GBufferLayout) -> Self {
        FlatColors { p, layout }
    }

    /// The background, encoded as the visibility buffer holds it.
    pub fn background(&self) -> u32 {
        u32::from_le_bytes(self.p.background)
    }

    /// The encoded colour of triangle `id` (the background for an id that names none): the
    /// 8-wide shader's ([`lit`] and [`encode8`] on its splatted sample), so the bytes are those
    /// of the g-buffer fill followed by [`shade_tile_to_target`]. A method, not a closure: a
    /// closure left out of line would lose the AVX2 target feature.
    ///
    /// Entries binned by reference take the colour the front end left in their chunk `chunk`
    /// ([`FlatColors::of_sources8`]), where it did.
    #[inline(always)]
    pub fn get<F: F8>(&self, chunk: usize, id: u32, tris: &FrameTris<'_>) -> u32 {
        if id & crate::binning::STORED == 0 {
            if let Some(c) = tris.chunks.get(chunk).and_then(|ch| ch.color(id)) {
                return c;
            }
        }
        match tris.source(id) {
            Some(src) => self.of_source::<F>(src as usize),
            None => self.background(),
        }
    }

    /// The encoded colour of source triangle `src` (the background for one the scene lacks).
    #[inline(always)]
    pub fn of_source<F: F8>(&self, src: usize) -> u32 {
        let (p, layout) = (self.p, self.layout);
        u32::from_le_bytes(match crate::gbuffer::flat_sample(p.scene, layout, src) {
            Some(s) => {
                let mats = layout.material.then_some([s.material as u16; 8]);
                let n = splat3::<F>(s.normal);
                let rgb = lit::<F>(p.scene, n, None, mats, p.emissive);
                encode8(p.encoding, rgb, F::I::splat(-1), p.background)[0]
            }
            None => p.background,
        })
    }

    /// [`FlatColors::of_source`] of eight source triangles, one per lane of one shader call:
    /// the front end's batch of eight. The shader and encoder work lane by lane, so each
    /// colour is the one [`FlatColors::of_source`] gives.
    #[inline(always)]
    pub fn of_sources8<F: F8>(&self, src: [usize; 8]) -> [u32; 8] {
        let (p, layout) = (self.p, self.layout);
        let scene = p.scene;
        let mut normal = [[0.0f32; 8]; 3];
        let mut mats = [0u16; 8];
        // `flat_sample`'s normal and material, without the rest of its sample.
        let mut whole = true;
        match &scene.normals {
            Normals::PerTriangle(nf) => {
                for (l, &s) in src.iter().enumerate() {
                    let m = scene.material_of(s);
                    match nf.get(s) {
                        Some(n) if (m as usize) < scene.materials.len() => {
                            normal[0][l] = n.x;
                            normal[1][l] = n.y;
                            normal[2][l] = n.z;
                            mats[l] = m as u16;
                        }
                        _ => whole = false,
                    }
                }
            }
            Normals::PerVertex(_) => whole = false,
        }
        if !whole {
            // A triangle or material the scene lacks: one at a time, as the tiles would.
            let mut out = [0; 8];
            for (o, &s) in out.iter_mut().zip(&src) {
                *o = self.of_source::<F>(s);
            }
            return out;
        }
        let n = normalize_or_zero8([F::new(normal[0]), F::new(normal[1]), F::new(normal[2])]);
        let rgb = lit::<F>(
            p.scene,
            n,
            None,
            layout.material.then_some(mats),
            p.emissive,
        );
        encode8(p.encoding, rgb, F::I::splat(-1), p.background).map(u32::from_le_bytes)
    }
}

/// A tile drawn with [`FlatColors`] values in its visibility buffer (cleared to
/// [`FlatColors::background`]), copied into its target rows: every pixel's colour is already
/// there.
#[inline(always)]
pub(crate) fn flat_values_to_target(
    rect: &TileRect,
    raster: &TileRaster,
    rows: &mut TileWindow<'_, [u8; 4]>,
) {
    let gpr = raster.size() / crate::raster::LANES;
    for (y, row) in rows.rows().enumerate().take(rect.h as usize) {
        for gx in 0..(rect.w as usize).div_ceil(8) {
            let px = raster.vis[y * gpr + gx]
                .to_array()
                .map(|v| (v as u32).to_le_bytes());
            put_pixels(row, gx, px);
        }
    }
}

/// [`shade_tile`] straight into the tile's target rows, encoded: no colour planes in between.
/// Only for tiles lit by the ambient term and directional lights alone with no specular
/// material (the 8-wide shader); returns false, writing nothing, for any other tile. The bytes
/// are those of [`shade_tile`] followed by the resolve.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(crate) fn shade_tile_to_target<F: F8>(
    p: &ShadeParams<'_>,
    tl: &TileLights,
    rect: &TileRect,
    raster: &TileRaster,
    g: &GBuffer,
    size: usize,
    rows: &mut TileWindow<'_, [u8; 4]>,
) -> bool {
    if tl.total() != 0 || !p.specular_free {
        return false;
    }
    if let Some(one) = OneLight::<F>::of(p, g.layout) {
        one.groups(rect, raster, g, size, rows);
        return true;
    }
    let mut sink = TargetSink {
        rows,
        enc: p.encoding,
        bg: p.background,
    };
    directional_groups::<F>(p, rect, raster, g, size, &mut sink);
    true
}

/// The common case of [`shade_tile_to_target`]: one directional light, no albedo or material
/// channel (every pixel takes material 0's diffuse colour), no emission, linear encoding.
/// Its constants are splatted once per tile and none of the general shader's per-group
/// choices remain; the operations are [`lit`]'s and [`encode8`]'s, in their order, so the
/// bytes are the same (`one_light_shader_matches_the_general_one`).
pub(crate) struct OneLight<F: F8> {
    ambient: [F; 3],
    dir: [F; 3],
    color: [F; 3],
    diffuse: [F; 3],
    bg: [u8; 4],
    /// Ambient, light and material colours each grey (three bitwise-equal channels, as under
    /// the spec's lighting): the three channels are the same operations on the same values,
    /// so one is computed and encoded, and stored in all three.
    grey: bool,
}

impl<F: F8> OneLight<F> {
    /// The constants, where the tile's scene and layout are this case.
    #[inline(always)]
    pub(crate) fn of(p: &ShadeParams<'_>, layout: GBufferLayout) -> Option<Self> {
        let scene = p.scene;
        let [light] = scene.lights.directional.as_slice() else {
            return None;
        };
        let plain =
            !layout.albedo && !layout.material && p.encoding == Encoding::Linear && !p.emissive;
        // `if`, not `bool::then`: its closure was compiled out of line, without AVX2.
        if !plain {
            return None;
        }
        let diffuse = scene.materials.first().map_or(Vec3::ZERO, |m| m.diffuse);
        let grey = |v: Vec3| v.x.to_bits() == v.y.to_bits() && v.y.to_bits() == v.z.to_bits();
        Some(OneLight {
            ambient: splat3::<F>(scene.lights.ambient),
            dir: splat3::<F>(light.direction),
            color: splat3::<F>(light.color),
            diffuse: splat3::<F>(diffuse),
            bg: p.background,
            grey: grey(scene.lights.ambient) && grey(light.color) && grey(diffuse),
        })
    }

    /// [`lit`]'s colour of normals `n` with one light and material 0's diffuse colour.
    /// Written out, not `array::from_fn`: its closure was compiled out of line, without AVX2.
    #[inline(always)]
    fn rgb(&self, n: [F; 3]) -> [F; 3] {
        let (a, c, m) = (self.ambient, self.color, self.diffuse);
        let ndl = self.n_dot_l(n);
        [
            m[0] * (a[0] + c[0] * ndl),
            m[1] * (a[1] + c[1] * ndl),
            m[2] * (a[2] + c[2] * ndl),
        ]
    }

    /// [`OneLight::rgb`]'s red channel alone: every channel, where the colours are grey.
    #[inline(always)]
    fn red(&self, n: [F; 3]) -> F {
        self.diffuse[0] * (self.ambient[0] + self.color[0] * self.n_dot_l(n))
    }

    /// The encoded colour of normals `n` in the lanes of `covered`, the background elsewhere;
    /// one channel computed for all three where `GREY`.
    #[inline(always)]
    fn encode<const GREY: bool>(&self, n: [F; 3], covered: F::I) -> F::I {
        if GREY {
            encode8_grey::<F>(self.red(n), covered, self.bg)
        } else {
            encode8_linear::<F>(self.rgb(n), covered, self.bg)
        }
    }

    /// `max(0, n · l)`, as [`lit`] computes it.
    #[inline(always)]
    fn n_dot_l(&self, n: [F; 3]) -> F {
        let d = self.dir;
        F::splat(0.0).max(n[0] * d[0] + n[1] * d[1] + n[2] * d[2])
    }

    /// Interpolates the tile's normals ([`normals_to`]) and shades and encodes them into its
    /// target rows, with no g-buffer: the bytes of [`GBuffer::fill`] then
    /// [`OneLight::groups`].
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn fill_and_shade(
        &self,
        layout: GBufferLayout,
        rect: &TileRect,
        raster: &TileRaster,
        tris: &FrameTris<'_>,
        scene: &Scene,
        cache: &mut NormalCache,
        rows: &mut TileWindow<'_, [u8; 4]>,
    ) {
        if self.grey {
            let mut sink = OneLightSink::<F, true> {
                one: self,
                rows,
                colours: [(NO_TRIANGLE, [0; 4]); COLOUR_SLOTS],
            };
            normals_to::<F>(layout, rect, raster, tris, scene, cache, &mut sink);
        } else {
            let mut sink = OneLightSink::<F, false> {
                one: self,
                rows,
                colours: [(NO_TRIANGLE, [0; 4]); COLOUR_SLOTS],
            };
            normals_to::<F>(layout, rect, raster, tris, scene, cache, &mut sink);
        }
    }

    /// Shades and encodes the tile's groups into its target rows.
    #[inline(always)]
    fn groups(
        &self,
        rect: &TileRect,
        raster: &TileRaster,
        g: &GBuffer,
        size: usize,
        rows: &mut TileWindow<'_, [u8; 4]>,
    ) {
        // A loop for each, so neither has the choice in it.
        if self.grey {
            self.groups_in::<true>(rect, raster, g, size, rows)
        } else {
            self.groups_in::<false>(rect, raster, g, size, rows)
        }
    }

    /// [`OneLight::groups`], with one channel computed for all three where `GREY`.
    #[inline(always)]
    fn groups_in<const GREY: bool>(
        &self,
        rect: &TileRect,
        raster: &TileRaster,
        g: &GBuffer,
        size: usize,
        rows: &mut TileWindow<'_, [u8; 4]>,
    ) {
        let gpr = size / crate::raster::LANES;
        let groups = (rect.w as usize).div_ceil(8);
        let n = &g.normal;
        for (y, row) in rows.rows().enumerate().take(rect.h as usize) {
            let at = y * size;
            let (Some(nx), Some(ny), Some(nz), Some(vis)) = (
                n[0].get(at..at + size),
                n[1].get(at..at + size),
                n[2].get(at..at + size),
                raster.vis.get(y * gpr..y * gpr + groups),
            ) else {
                continue;
            };
            for (gx, &vis) in vis.iter().enumerate() {
                let vis = F::I::from_wide(vis);
                let empty = vis.cmp_eq(F::I::splat(NO_TRIANGLE as i32));
                // Lanes, not pixel arrays, on both sides: arrays merged through the stack.
                let px = if empty.all() {
                    F::I::splat(u32::from_le_bytes(self.bg) as i32)
                } else {
                    let i = gx * 8;
                    let n = [group8::<F>(nx, i), group8::<F>(ny, i), group8::<F>(nz, i)];
                    self.encode::<GREY>(n, !empty)
                };
                put_pixels(row, gx, pixels8(px));
            }
        }
    }
}

/// [`OneLight`] shading the normals of [`normals_to`] into a tile's target rows as they come:
/// [`OneLight::groups`]'s colours and bytes, without the g-buffer's normal planes between the
/// fill and the shader, and one colour per tile for a triangle whose normal does not vary.
struct OneLightSink<'s, 'r, 'w, F: F8, const GREY: bool> {
    one: &'s OneLight<F>,
    rows: &'r mut TileWindow<'w, [u8; 4]>,
    /// The encoded colours of the tile's uniform triangles, direct-mapped by the low bits of
    /// their ids, as the g-buffer's attribute cache maps them: `(id, colour)`, with
    /// [`NO_TRIANGLE`] in a slot not yet filled.
    colours: [(u32, [u8; 4]); COLOUR_SLOTS],
}

/// Slots of [`OneLightSink::colours`] (a power of two): as many as the attribute cache has.
const COLOUR_SLOTS: usize = 32;

impl<F: F8, const GREY: bool> NormalSink<F> for OneLightSink<'_, '_, '_, F, GREY> {
    #[inline(always)]
    fn background(&mut self, y: usize, gx: usize) {
        let bg = self.one.bg;
        put_pixels(self.rows.row(y), gx, [bg; 8]);
    }

    #[inline(always)]
    fn uniform(&mut self, y: usize, gx: usize, run: usize, id: u32, face: [F; 3]) {
        let k = id as usize & (COLOUR_SLOTS - 1);
        if self.colours[k].0 != id {
            // Every lane the same normal, so every lane the same colour: encoded once per
            // triangle (until another one takes its slot).
            let n = normalize_or_zero8(face);
            let c =
                (self.one.encode::<GREY>(n, F::I::splat(-1)).to_array()[0] as u32).to_le_bytes();
            self.colours[k] = (id, c);
        }
        let px = self.colours[k].1;
        if let Some(dst) = self.rows.row(y).get_mut(gx * 8..(gx + run) * 8) {
            dst.fill(px);
        }
    }

    #[inline(always)]
    fn group(&mut self, y: usize, gx: usize, n: [F; 3], covered: F::I) {
        let px = pixels8(self.one.encode::<GREY>(n, covered));
        put_pixels(self.rows.row(y), gx, px);
    }
}

/// The 8 values of `plane` from index `i` (zero past its end).
#[inline(always)]
fn group8<F: F8>(plane: &[f32], i: usize) -> F {
    F::new(
        plane
            .get(i..i + 8)
            .and_then(|v| v.try_into().ok())
            .unwrap_or([0.0; 8]),
    )
}

/// A vector in every lane, one `F` per component.
#[inline(always)]
fn splat3<F: F8>(v: Vec3) -> [F; 3] {
    [F::splat(v.x), F::splat(v.y), F::splat(v.z)]
}

/// The 8-wide directional shader over a tile's g-buffer, each group to `sink`.
#[inline(always)]
fn directional_groups<F: F8>(
    p: &ShadeParams<'_>,
    rect: &TileRect,
    raster: &TileRaster,
    g: &GBuffer,
    size: usize,
    sink: &mut impl GroupSink<F>,
) {
    let layout = g.layout;
    let gpr = size / crate::raster::LANES;
    for y in 0..rect.h as usize {
        for gx in 0..(rect.w as usize).div_ceil(8) {
            let i = y * size + gx * 8;
            let vis = F::I::from_wide(raster.vis[y * gpr + gx]);
            let empty = vis.cmp_eq(F::I::splat(NO_TRIANGLE as i32));
            if empty.all() {
                sink.group(y, gx, None);
                continue;
            }
            let n = [
                group8::<F>(&g.normal[0], i),
                group8::<F>(&g.normal[1], i),
                group8::<F>(&g.normal[2], i),
            ];
            // `if`, not `bool::then`: its closure was compiled out of line, without AVX2.
            let albedo = if layout.albedo {
                Some([
                    group8::<F>(&g.albedo[0], i),
                    group8::<F>(&g.albedo[1], i),
                    group8::<F>(&g.albedo[2], i),
                ])
            } else {
                None
            };
            // Empty lanes hold stale ids; `lit` looks them up with `get`, so they are harmless.
            let materials = layout
                .material
                .then(|| std::array::from_fn(|l| g.material[i + l]));
            let rgb = lit::<F>(p.scene, n, albedo, materials, p.emissive);
            sink.group(y, gx, Some((rgb, !empty)));
        }
    }
}

/// The directional shader's colour of 8 pixels: ambient plus each directional light's
/// `max(0, n·l)` term, times the albedo (`albedo`, or the diffuse colour of each lane's
/// material, or of material 0 where the layout has no material ids), plus the materials'
/// emission where any material emits.
#[inline(always)]
fn lit<F: F8>(
    scene: &Scene,
    n: [F; 3],
    albedo: Option<[F; 3]>,
    materials: Option<[u16; 8]>,
    any_emissive: bool,
) -> [F; 3] {
    // Splatted per group rather than collected once: no allocation per tile, and a broadcast
    // costs next to nothing beside the group's arithmetic.
    let mut diffuse = splat3::<F>(scene.lights.ambient);
    for light in &scene.lights.directional {
        let (d, c) = (splat3::<F>(light.direction), splat3::<F>(light.color));
        // `0.max(x)` is `0 < x ? x : 0`: NaN gives 0, as `f32::max` does.
        let ndl = F::splat(0.0).max(n[0] * d[0] + n[1] * d[1] + n[2] * d[2]);
        for k in 0..3 {
            diffuse[k] = diffuse[k] + c[k] * ndl;
        }
    }
    let material = |m: usize| scene.materials.get(m);
    let mut albedo = match (albedo, materials) {
        (Some(a), _) => a,
        (None, Some(ids)) => {
            let d = ids.map(|m| material(m as usize).map_or(Vec3::ZERO, |m| m.diffuse));
            [
                F::new(d.map(|v| v.x)),
                F::new(d.map(|v| v.y)),
                F::new(d.map(|v| v.z)),
            ]
        }
        (None, None) => splat3::<F>(material(0).map_or(Vec3::ZERO, |m| m.diffuse)),
    };
    for k in 0..3 {
        albedo[k] = albedo[k] * diffuse[k];
    }
    if any_emissive {
        let ids = materials.unwrap_or([0; 8]);
        let em = ids.map(|m| material(m as usize).map_or(Vec3::ZERO, |m| m.emissive));
        for k in 0..3 {
            albedo[k] = F::new(em.map(|v| v[k])) + albedo[k];
        }
    }
    albedo
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::DirectionalLight;
    use crate::target::{split_target, Target};
    use wide::{f32x8, i32x8};

    /// The plain layout: no albedo, no material ids (the view depth does not matter).
    fn plain() -> GBufferLayout {
        GBufferLayout {
            albedo: false,
            material: false,
            view_depth: false,
            filter: crate::texture::Filter::Bilinear,
        }
    }

    /// A scene of one coloured light and material, nothing drawn (the shader reads only its
    /// lights and materials).
    fn lit_scene() -> Scene {
        let mut s = Scene::new();
        s.materials[0].diffuse = Vec3::new(0.9, 0.55, 0.3);
        s.lights.ambient = Vec3::new(0.1, 0.2, 0.05);
        s.lights.directional = vec![DirectionalLight {
            direction: Vec3::new(0.3, -0.8, 0.52).normalize(),
            color: Vec3::new(1.2, 0.7, 0.95),
        }];
        s
    }

    /// A tile of `size` pixels whose visibility and normals come from `seed`: background
    /// lanes, whole empty groups, unit normals, and zero, huge, tiny, infinite and NaN ones.
    fn tile(size: usize, seed: u64) -> (TileRaster, GBuffer) {
        let mut x = seed;
        let mut next = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        let mut raster = TileRaster::new(size);
        for v in raster.vis.iter_mut() {
            let empty_group = next() % 5 == 0;
            *v = i32x8::new(std::array::from_fn(|_| {
                if empty_group || next() % 4 == 0 {
                    NO_TRIANGLE as i32
                } else {
                    (next() % 1000) as i32
                }
            }));
        }
        let mut g = GBuffer::new(size);
        g.prepare(plain());
        let special = [0.0, -0.0, 1e30, -1e-30, f32::INFINITY, f32::NAN, 1.0, -1.0];
        for i in 0..size * size {
            let r = next();
            let unit = |k: u64| ((r >> (k * 16)) & 0xffff) as f32 / 32768.0 - 1.0;
            let v = Vec3::new(unit(0), unit(1), unit(2)).normalize_or_zero();
            for (k, plane) in g.normal.iter_mut().enumerate() {
                plane[i] = if r >> 60 == 0 {
                    special[(r >> (8 * k)) as usize % special.len()]
                } else {
                    v[k]
                };
            }
        }
        (raster, g)
    }

    /// Shades one tile of a `w × h` image into a fresh buffer, with `one` or the general shader.
    fn shade(
        p: &ShadeParams<'_>,
        r: &TileRaster,
        g: &GBuffer,
        w: u32,
        h: u32,
        one: bool,
    ) -> Vec<[u8; 4]> {
        let size = r.size();
        let grid = crate::binning::TileGrid::new(w, h, size as u32);
        let mut color = vec![[7u8; 4]; (w * h) as usize];
        let mut t = Target::new(w, h, &mut color, None).unwrap();
        let mut tiles = split_target(&mut t, &grid).unwrap();
        let rect = grid.rect(0);
        let rows = &mut tiles[0].color;
        if one {
            OneLight::<f32x8>::of(p, g.layout)
                .expect("the plain case")
                .groups(&rect, r, g, size, rows);
        } else {
            let mut sink = TargetSink {
                rows,
                enc: p.encoding,
                bg: p.background,
            };
            directional_groups::<f32x8>(p, &rect, r, g, size, &mut sink);
        }
        drop(tiles);
        color
    }

    #[test]
    fn one_light_shader_matches_the_general_one() {
        let s = lit_scene();
        let p = ShadeParams::new(&s, Encoding::Linear, [10, 20, 30, 40]);
        // A whole tile, and one cut by the image's right and bottom edges (29 × 21 of 32).
        for (w, h, seed) in [(32, 32, 1), (29, 21, 2), (64, 40, 3)] {
            let (r, g) = tile(32, seed);
            let one = shade(&p, &r, &g, w, h, true);
            let general = shade(&p, &r, &g, w, h, false);
            assert_eq!(one, general, "{w}x{h}");
            // Both wrote the tile: background where no triangle, lit pixels elsewhere.
            let tw = w.min(32) as usize;
            for y in 0..h.min(32) as usize {
                for x in 0..tw {
                    let px = one[y * w as usize + x];
                    let covered = r.vis_at(x, y) != NO_TRIANGLE;
                    assert_eq!(px == [10, 20, 30, 40], !covered, "pixel {x},{y}");
                }
            }
        }
    }

    #[test]
    fn binned_pairs_are_the_tiles_lights() {
        // The frame's pair count (FrameStats::light_tile_pairs) against the tiles' lists,
        // culled and not, and with no point light at all.
        let (mut scene, camera) = crate::demo::demo_scene();
        let grid = crate::binning::TileGrid::new(300, 200, 32);
        let mut fl = FrameLights::default();
        for (n, cull) in [(40, true), (40, false), (0, true)] {
            let b = scene.bounds.unwrap();
            scene.lights.points = crate::demo::scatter_lights(&b, n, b.radius() * 0.1, 3);
            fl.prepare(&scene, &camera, &grid, cull);
            let sum: usize = (0..grid.count()).map(|t| fl.binned(t)).sum();
            assert_eq!(fl.pairs(), sum, "{n} lights, cull {cull}");
            assert_eq!(sum == 0, n == 0, "{n} lights, cull {cull}");
        }
    }

    #[test]
    fn grey_one_light_shader_matches_the_general_one() {
        // The spec's lighting and grey: one channel computed for three. Any channel of any of
        // the three colours off grey (by one bit) takes the three-channel loop.
        let mut s = Scene::new();
        s.lights = crate::scene::Lights::scene_spec();
        s.materials[0].diffuse = Vec3::splat(0.8);
        let p = ShadeParams::new(&s, Encoding::Linear, [10, 20, 30, 40]);
        assert!(OneLight::<f32x8>::of(&p, plain()).unwrap().grey);
        for (w, h, seed) in [(32, 32, 5), (29, 21, 6)] {
            let (r, g) = tile(32, seed);
            let one = shade(&p, &r, &g, w, h, true);
            assert_eq!(one, shade(&p, &r, &g, w, h, false), "{w}x{h}");
            let lit = one.iter().filter(|px| px[3] == 255).count();
            assert!(
                one.iter()
                    .any(|px| px[3] == 255 && px[0] > 40 && px[0] == px[1]),
                "{lit} lit pixels, none grey"
            );
        }
        let off = |v: Vec3| Vec3::new(v.x, f32::from_bits(v.y.to_bits() + 1), v.z);
        for k in 0..3 {
            let mut t = s.clone();
            match k {
                0 => t.lights.ambient = off(t.lights.ambient),
                1 => t.lights.directional[0].color = off(t.lights.directional[0].color),
                _ => t.materials[0].diffuse = off(t.materials[0].diffuse),
            }
            let p = ShadeParams::new(&t, Encoding::Linear, [0; 4]);
            assert!(
                !OneLight::<f32x8>::of(&p, plain()).unwrap().grey,
                "colour {k}"
            );
        }
    }

    #[test]
    fn one_light_colour_is_the_general_shaders_to_the_bit() {
        let s = lit_scene();
        let p = ShadeParams::new(&s, Encoding::Linear, [0; 4]);
        let one = OneLight::<f32x8>::of(&p, plain()).unwrap();
        let (_, g) = tile(32, 4);
        for i in (0..32 * 32).step_by(8) {
            let n = [0, 1, 2].map(|k| f32x8::new(g.normal[k][i..i + 8].try_into().unwrap()));
            let a = one.rgb(n).map(|c| c.to_array().map(f32::to_bits));
            let b = lit::<f32x8>(&s, n, None, None, false).map(|c| c.to_array().map(f32::to_bits));
            assert_eq!(a, b, "group {i}");
        }
    }

    #[test]
    fn one_light_shader_is_only_for_its_case() {
        let s = lit_scene();
        let lin = |s| ShadeParams::new(s, Encoding::Linear, [0; 4]);
        assert!(OneLight::<f32x8>::of(&lin(&s), plain()).is_some());
        let srgb = ShadeParams::new(&s, Encoding::Srgb, [0; 4]);
        assert!(OneLight::<f32x8>::of(&srgb, plain()).is_none());
        for layout in [
            GBufferLayout {
                albedo: true,
                ..plain()
            },
            GBufferLayout {
                material: true,
                ..plain()
            },
        ] {
            assert!(OneLight::<f32x8>::of(&lin(&s), layout).is_none());
        }
        let mut two = s.clone();
        two.lights.directional.push(two.lights.directional[0]);
        let mut none = s.clone();
        none.lights.directional.clear();
        let mut glowing = s.clone();
        glowing.materials[0].emissive = Vec3::splat(0.1);
        for other in [&two, &none, &glowing] {
            assert!(OneLight::<f32x8>::of(&lin(other), plain()).is_none());
        }
    }
}
