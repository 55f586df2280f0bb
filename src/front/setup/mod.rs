//! Stage 3, triangle set-up: snapped vertices to edge equations, a depth plane, perspective
//! barycentric planes and a pixel bounding box.
//!
//! Conventions (the module a reader checks first when two renderers disagree):
//! * window space: x right, y **down**, pixel `(px, py)` covers `[px, px+1) × [py, py+1)`, its
//!   sample at the centre `(px + 0.5, py + 0.5)`;
//! * vertices are snapped to [`SUBPIXEL_BITS`](crate::limits::SUBPIXEL_BITS) = 8 fractional bits
//!   (round to nearest, ties to even) relative to the target's centre pixel;
//! * triangles are re-ordered so the signed area is positive; a triangle is front-facing when its
//!   original order is counter-clockwise as seen on screen (OpenGL's default, `GL_CCW`);
//! * coverage: a sample is inside when all three edge functions are positive, or zero on a *top*
//!   edge (exactly horizontal, the other vertex below it) or a *left* edge (D3D's top-left rule),
//!   so two triangles sharing an edge cover each sample on it exactly once;
//! * depth: the window depth `z_ndc / 2 + 1/2` interpolated linearly in screen space (a plane
//!   through the snapped vertices), clamped to the triangle's depth range;
//! * attributes: perspective-correct, from planes of `β_k / w` and `1 / w` (`β` = barycentric
//!   weights of the source triangle's corners), so clipped triangles interpolate the source.
//!
//! Edge function of the edge `a → b` at sample `P`, in sub-pixel units:
//! `E(P) = (b.x − a.x)(P.y − a.y) − (b.y − a.y)(P.x − a.x)`. Samples step by whole pixels, i.e.
//! by multiples of 256, so `E + bias >= 0` ⇔ `⌊(K + bias) / 256⌋ + a·px + b·py >= 0` with
//! integer per-pixel steps `a = −Δy`, `b = Δx`: the rasterizer only ever needs the integer
//! `⌊(K + bias)/256⌋` (an arithmetic shift) and the steps (see [`TriSetup::edge_at`]).

pub(crate) mod lanes;

use glam::Vec3;

use crate::front::clip::ClipVertex;
use crate::front::viewport::{ScreenVertex, Viewport};

/// A linear function of the pixel position, evaluated relative to a reference point:
/// `f(px, py) = c + dx · (px − x_ref) + dy · (py − y_ref)`, in that order of operations.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Plane {
    /// Value at the reference point.
    pub c: f32,
    /// Change per pixel in x.
    pub dx: f32,
    /// Change per pixel in y.
    pub dy: f32,
}

impl Plane {
    /// Evaluates at an offset `(fx, fy)` from the reference point.
    #[inline(always)]
    pub fn eval(&self, fx: f32, fy: f32) -> f32 {
        self.c + self.dx * fx + self.dy * fy
    }
}

/// The rasterizer's view of a triangle.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TriSetup {
    /// Edge steps per pixel in x (`−Δy`), edges `v0→v1`, `v1→v2`, `v2→v0`.
    pub a: [i32; 3],
    /// Edge steps per pixel in y (`Δx`).
    pub b: [i32; 3],
    /// Exact edge values `E + bias` at the sample of pixel `(0, 0)`, in sub-pixel² units.
    pub k0: [i64; 3],
    /// Inclusive pixel bounds `[x0, y0, x1, y1]`, clipped to the target; never empty.
    pub bbox: [i32; 4],
    /// Window depth.
    pub z: Plane,
    /// Depth range of the vertices (interpolated depth is clamped to it).
    pub zmin: f32,
    /// See [`TriSetup::zmin`].
    pub zmax: f32,
    /// Pixel-space reference point of the planes (vertex 0, relative to pixel centres).
    pub x_ref: f32,
    /// See [`TriSetup::x_ref`].
    pub y_ref: f32,
    /// `FLAG_*` bits; bits 24..31 hold the sub-pixel bits of the snapped coordinates.
    pub flags: u32,
}

/// The triangle's material discards texels by alpha (it needs a per-pixel test in raster).
pub const FLAG_ALPHA_TEST: u32 = 1;
/// The triangle was front-facing.
pub const FLAG_FRONT: u32 = 2;
/// The triangle's material is partly transparent: it is drawn in the forward pass after opaque
/// shading, blended back to front.
pub const FLAG_TRANSPARENT: u32 = 4;
/// Depth is stored unsigned normalized: the interpolated value (already scaled to `2^n − 1`) is
/// rounded to an integer per sample before the test.
pub const FLAG_UNORM_DEPTH: u32 = 8;

impl TriSetup {
    /// Edge `k`'s value at pixel `(px, py)` in per-pixel units; covered iff all three are >= 0.
    #[inline]
    pub fn edge_at(&self, k: usize, px: i32, py: i32) -> i64 {
        (self.k0[k] >> self.subpixel_bits())
            + self.a[k] as i64 * px as i64
            + self.b[k] as i64 * py as i64
    }

    /// Edge `k`'s exact value `E + bias` at the sample of pixel `(px, py)`, in sub-pixel² units
    /// (the signed distance from the edge in sub-pixels, times the edge's length in sub-pixels).
    #[inline]
    pub fn edge_exact(&self, k: usize, px: i32, py: i32) -> i64 {
        self.k0[k]
            + (1i64 << self.subpixel_bits())
                * (self.a[k] as i64 * px as i64 + self.b[k] as i64 * py as i64)
    }

    /// Fractional bits of the vertices this set-up was made from.
    #[inline(always)]
    pub fn subpixel_bits(&self) -> u32 {
        self.flags >> 24
    }

    #[cfg(test)]
    /// Whether pixel `(px, py)` is covered (the scalar reference of the SIMD rasterizer).
    #[inline]
    pub fn covers(&self, px: i32, py: i32) -> bool {
        px >= self.bbox[0]
            && px <= self.bbox[2]
            && py >= self.bbox[1]
            && py <= self.bbox[3]
            && (0..3).all(|k| self.edge_at(k, px, py) >= 0)
    }

    /// The interpolated, clamped (and for unorm formats rounded) depth at pixel `(px, py)`.
    #[inline]
    pub fn depth_at(&self, px: i32, py: i32) -> f32 {
        let z = self
            .z
            .eval(px as f32 - self.x_ref, py as f32 - self.y_ref)
            .clamp(self.zmin, self.zmax);
        if self.flags & FLAG_UNORM_DEPTH != 0 {
            z.round_ties_even()
        } else {
            z
        }
    }

    /// The same triangle sampled `(dx, dy)` sub-pixel units away from every pixel centre (a
    /// multisample position). Exact: the edge constants move by `a·dx + b·dy`, and the planes'
    /// reference point by a multiple of `1/16` pixel, which f32 holds exactly. The pixel box
    /// already includes the viewport's sample margin.
    #[inline]
    pub fn shifted(mut self, dx: i32, dy: i32) -> TriSetup {
        for k in 0..3 {
            self.k0[k] += self.a[k] as i64 * dx as i64 + self.b[k] as i64 * dy as i64;
        }
        let inv_one = 1.0 / (1i32 << self.subpixel_bits()) as f32;
        self.x_ref -= dx as f32 * inv_one;
        self.y_ref -= dy as f32 * inv_one;
        self
    }
}

/// What the g-buffer pass needs to interpolate a triangle's attributes.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TriAttr {
    /// Index of the source triangle in the scene.
    pub src: u32,
    /// `1/w`.
    pub w: Plane,
    /// `β1 / w`: source corner 1's weight, divided by w.
    pub b1: Plane,
    /// `β2 / w`.
    pub b2: Plane,
    /// Reference point (same as the [`TriSetup`]'s).
    pub x_ref: f32,
    /// See [`TriAttr::x_ref`].
    pub y_ref: f32,
}

impl TriAttr {
    /// The planes sampled `(dx, dy)` sub-pixel units (of `one` per pixel) away from pixel
    /// centres, as [`TriSetup::shifted`].
    #[inline]
    pub fn shifted(mut self, dx: i32, dy: i32, one: i32) -> TriAttr {
        let inv_one = 1.0 / one as f32;
        self.x_ref -= dx as f32 * inv_one;
        self.y_ref -= dy as f32 * inv_one;
        self
    }

    /// Perspective-correct weights `(β0, β1, β2)` of the source corners and the clip `w` at a
    /// pixel.
    #[inline]
    pub fn weights(&self, px: i32, py: i32) -> (Vec3, f32) {
        let fx = px as f32 - self.x_ref;
        let fy = py as f32 - self.y_ref;
        let iw = self.w.eval(fx, fy);
        let w = 1.0 / iw;
        let b1 = self.b1.eval(fx, fy) * w;
        let b2 = self.b2.eval(fx, fy) * w;
        (Vec3::new(1.0 - b1 - b2, b1, b2), w)
    }
}

/// Why a triangle produced no set-up.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Rejected {
    /// Zero area after snapping.
    Degenerate,
    /// Back-facing with culling on.
    BackFace,
    /// No pixel centre inside its bounding box (or the box is off the target).
    NoSamples,
    /// A non-finite depth or `1/w` (degenerate projection).
    NonFinite,
}

/// One corner as set-up sees it.
#[derive(Clone, Copy, Debug)]
pub struct SetupVertex {
    /// Snapped window position and depth.
    pub s: ScreenVertex,
    /// Source-triangle weights.
    pub bary: Vec3,
}

impl SetupVertex {
    /// A corner of an unclipped triangle (weight 1 on source corner `i`).
    #[inline]
    pub fn original(s: ScreenVertex, i: usize) -> SetupVertex {
        let mut bary = Vec3::ZERO;
        bary[i] = 1.0;
        SetupVertex { s, bary }
    }

    /// A corner produced by the clipper. `originals` are the vertex phase's snapped corners of
    /// the source triangle: an unchanged corner reuses them bit for bit, so a clipped triangle
    /// and its unclipped neighbour snap their shared vertex identically.
    #[inline]
    pub fn clipped(c: &ClipVertex, originals: &[ScreenVertex; 3], vp: &Viewport) -> SetupVertex {
        match c.original {
            Some(i) => SetupVertex::original(originals[i as usize], i as usize),
            None => SetupVertex {
                s: vp.project64(c.pos),
                bary: c.bary.as_vec3(),
            },
        }
    }
}

/// `ceil(a / 2^bits)`. A shift, not a division: `one` is a run-time power of two, and an
/// integer division per box corner is a visible share of set-up on million-triangle meshes.
#[inline]
fn ceil_shr(a: i32, bits: u32) -> i32 {
    -((-a) >> bits)
}

/// A triangle that passed [`classify`]: oriented (positive area), with its pixel box.
#[derive(Clone, Copy, Debug)]
pub struct Classified {
    /// The corners, re-ordered so the signed area is positive.
    pub v: [SetupVertex; 3],
    /// Twice the area in sub-pixel² units (> 0).
    pub area: i64,
    /// Front-facing (counter-clockwise on screen as submitted).
    pub front: bool,
    /// Inclusive pixel box `[x0, y0, x1, y1]` on the target, never empty.
    pub bbox: [i32; 4],
}

/// The cheap part of set-up: area, orientation, culling and the pixel box. Everything the
/// front end needs to reject a triangle or bin a small one; [`raster_setup`] and
/// [`attr_setup`] finish the job (in the tile, for triangles that are binned by reference).
#[inline(always)]
pub fn classify(
    v: [SetupVertex; 3],
    vp: &Viewport,
    cull_back: bool,
) -> Result<Classified, Rejected> {
    let c = classify_binned(v, vp);
    if c.area == 0 {
        return Err(Rejected::Degenerate);
    }
    if cull_back && !c.front {
        return Err(Rejected::BackFace);
    }
    let [x0, y0, x1, y1] = c.bbox;
    if x0 > x1 || y0 > y1 {
        return Err(Rejected::NoSamples);
    }
    let finite = |s: &ScreenVertex| s.z.is_finite() && s.inv_w.is_finite() && s.inv_w > 0.0;
    if !c.v.iter().all(|v| finite(&v.s)) {
        return Err(Rejected::NonFinite);
    }
    Ok(c)
}

/// [`classify`] without its checks: area, orientation (corners re-ordered so the area is
/// positive) and the pixel box, which may be empty. For a triangle that already passed
/// `classify` this frame (one binned by reference, set up again in its tiles): the same corners
/// and viewport give the same result. A triangle that would fail the checks gets a
/// meaningless but harmless set-up (no memory is touched outside the tile either way).
#[inline(always)]
pub fn classify_binned(v: [SetupVertex; 3], vp: &Viewport) -> Classified {
    let [v0, mut v1, mut v2] = v;
    let area = (v1.s.x as i64 - v0.s.x as i64) * (v2.s.y as i64 - v0.s.y as i64)
        - (v2.s.x as i64 - v0.s.x as i64) * (v1.s.y as i64 - v0.s.y as i64);
    // y points down, so counter-clockwise on screen has negative area here.
    let front = area < 0;
    let area = if front {
        std::mem::swap(&mut v1, &mut v2);
        -area
    } else {
        area
    };
    // Pixel box: pixels whose centre lies in the snapped vertices' box (grown by the sample
    // margin when multisampling).
    let one = vp.one;
    let half = one / 2;
    let m = vp.sample_margin;
    let xmin = v0.s.x.min(v1.s.x).min(v2.s.x) - m;
    let xmax = v0.s.x.max(v1.s.x).max(v2.s.x) + m;
    let ymin = v0.s.y.min(v1.s.y).min(v2.s.y) - m;
    let ymax = v0.s.y.max(v1.s.y).max(v2.s.y) + m;
    // Floor division by `one = 2^bits` is an arithmetic shift right.
    let bits = vp.bits;
    let x0 = (vp.cx + ceil_shr(xmin - half, bits)).max(0);
    let x1 = (vp.cx + ((xmax - half) >> bits)).min(vp.width as i32 - 1);
    let y0 = (vp.cy + ceil_shr(ymin - half, bits)).max(0);
    let y1 = (vp.cy + ((ymax - half) >> bits)).min(vp.height as i32 - 1);
    Classified {
        v: [v0, v1, v2],
        area,
        front,
        bbox: [x0, y0, x1, y1],
    }
}

/// The snapped corners of source triangle `t` as unclipped set-up vertices, or `None` for an
/// index past `screen` (written out, not `[0, 1, 2].map`: that stays a call per triangle in
/// the tile phase).
#[inline(always)]
pub fn source_corners(screen: &[ScreenVertex], t: &[u32; 3]) -> Option<[SetupVertex; 3]> {
    let (a, b, c) = (
        screen.get(t[0] as usize)?,
        screen.get(t[1] as usize)?,
        screen.get(t[2] as usize)?,
    );
    Some([
        SetupVertex::original(*a, 0),
        SetupVertex::original(*b, 1),
        SetupVertex::original(*c, 2),
    ])
}

/// Linear functions of the pixel position through the three corners' values.
struct Planes {
    e1x: f32,
    e1y: f32,
    e2x: f32,
    e2y: f32,
    inv_area: f32,
}

impl Planes {
    fn new(c: &Classified, one: i32) -> Planes {
        let inv_one = 1.0 / one as f32;
        let [v0, v1, v2] = c.v;
        Planes {
            e1x: (v1.s.x - v0.s.x) as f32 * inv_one,
            e1y: (v1.s.y - v0.s.y) as f32 * inv_one,
            e2x: (v2.s.x - v0.s.x) as f32 * inv_one,
            e2y: (v2.s.y - v0.s.y) as f32 * inv_one,
            inv_area: (one as f32 * one as f32) / c.area as f32,
        }
    }
    #[inline]
    fn plane(&self, f0: f32, f1: f32, f2: f32) -> Plane {
        let (d1, d2) = (f1 - f0, f2 - f0);
        Plane {
            c: f0,
            dx: (d1 * self.e2y - d2 * self.e1y) * self.inv_area,
            dy: (d2 * self.e1x - d1 * self.e2x) * self.inv_area,
        }
    }
}

/// The rasterizer's part of set-up: edge equations with the fill-rule bias, the depth plane.
#[inline(always)]
pub fn raster_setup(c: &Classified, vp: &Viewport, flags: u32) -> TriSetup {
    let one = vp.one;
    let half = one / 2;
    let [v0, v1, v2] = c.v;
    let verts = [v0.s, v1.s, v2.s];
    let mut t = TriSetup {
        bbox: c.bbox,
        flags: flags
            | if c.front { FLAG_FRONT } else { 0 }
            | if vp.depth.unorm_scale().is_some() {
                FLAG_UNORM_DEPTH
            } else {
                0
            }
            | (vp.bits << 24),
        ..TriSetup::default()
    };
    let ox = (half - vp.cx * one) as i64;
    let oy = (half - vp.cy * one) as i64;
    for k in 0..3 {
        let (a, b) = (verts[k], verts[(k + 1) % 3]);
        let (dx, dy, bias) = edge(&a, &b);
        let kconst = dx * (oy - a.y as i64) - dy * (ox - a.x as i64) + bias;
        t.a[k] = -dy as i32;
        t.b[k] = dx as i32;
        t.k0[k] = kconst;
    }
    // Planes relative to vertex 0, in pixels from pixel-centre coordinates: pixel px's centre is
    // at x = px + 0.5, and vertex 0 at cx + X0/256, so fx = px - (cx + X0/256 - 0.5). Both terms
    // are exact in f32 for the guard band's range.
    let inv_one = 1.0 / one as f32;
    t.x_ref = vp.cx as f32 + v0.s.x as f32 * inv_one - 0.5;
    t.y_ref = vp.cy as f32 + v0.s.y as f32 * inv_one - 0.5;
    t.z = Planes::new(c, one).plane(v0.s.z, v1.s.z, v2.s.z);
    t.zmin = v0.s.z.min(v1.s.z).min(v2.s.z);
    t.zmax = v0.s.z.max(v1.s.z).max(v2.s.z);
    t
}

/// Edge `a → b` of a positively oriented triangle: `(Δx, Δy, bias)`, the bias being the fill
/// rule's (0 on a top or left edge, −1 elsewhere, so a sample exactly on any other edge is out).
#[inline(always)]
fn edge(a: &ScreenVertex, b: &ScreenVertex) -> (i64, i64, i64) {
    let dx = b.x as i64 - a.x as i64;
    let dy = b.y as i64 - a.y as i64;
    let top_left = (dy == 0 && dx > 0) || dy < 0;
    (dx, dy, if top_left { 0 } else { -1 })
}

/// Whether a triangle whose pixel box spans at most 2 × 2 pixels covers any of their centres:
/// what [`raster_setup`]'s edges and [`TriSetup::edge_at`] decide there, without the rest of
/// the set-up. Most triangles of a mesh much finer than the pixel grid cover none, and the front
/// end drops them instead of binning them.
///
/// `edge_at(k, px, py) = (k0 >> bits) + a·px + b·py` is `floor(E / one)` of the exact edge
/// value `E = Δx·(sy − y_a) − Δy·(sx − x_a) + bias` at the centre's sub-pixel position
/// `(sx, sy)`, and a floor is `>= 0` exactly when `E` is; so this tests `E` directly.
///
/// Only for pixel-centre sampling (no multisampling) and a classified triangle's box; a larger
/// box answers `true` (not looked at).
#[inline(always)]
pub fn covers_a_centre(c: &Classified, vp: &Viewport) -> bool {
    let [x0, y0, x1, y1] = c.bbox;
    if x1 - x0 > 1 || y1 - y0 > 1 {
        return true;
    }
    let (one, half) = (vp.one as i64, (vp.one / 2) as i64);
    let sx = (x0 - vp.cx) as i64 * one + half;
    let sy = (y0 - vp.cy) as i64 * one + half;
    let verts = [c.v[0].s, c.v[1].s, c.v[2].s];
    // Per sample (x0, y0), (x1, y0), (x0, y1), (x1, y1): whether every edge is >= 0 there. A
    // box one pixel wide or high tests its pixels twice.
    let (wide, high) = ((x1 > x0) as i64, (y1 > y0) as i64);
    let mut inside = [true; 4];
    for k in 0..3 {
        let (a, b) = (&verts[k], &verts[(k + 1) % 3]);
        let (dx, dy, bias) = edge(a, b);
        let e = dx * (sy - a.y as i64) - dy * (sx - a.x as i64) + bias;
        let (ex, ey) = (-dy * one * wide, dx * one * high);
        inside[0] &= e >= 0;
        inside[1] &= e + ex >= 0;
        inside[2] &= e + ey >= 0;
        inside[3] &= e + ex + ey >= 0;
    }
    inside.iter().any(|&i| i)
}

/// The g-buffer's part of set-up: perspective planes of the source corners' weights.
#[inline(always)]
pub fn attr_setup(c: &Classified, t: &TriSetup, src: u32) -> TriAttr {
    let [v0, v1, v2] = c.v;
    let p = Planes::new(c, 1 << t.subpixel_bits());
    let (w0, w1, w2) = (v0.s.inv_w, v1.s.inv_w, v2.s.inv_w);
    TriAttr {
        src,
        w: p.plane(w0, w1, w2),
        b1: p.plane(v0.bary.y * w0, v1.bary.y * w1, v2.bary.y * w2),
        b2: p.plane(v0.bary.z * w0, v1.bary.z * w1, v2.bary.z * w2),
        x_ref: t.x_ref,
        y_ref: t.y_ref,
    }
}

/// Sort key of the transparent pass: the mean view depth `w` of the three corners. Apart from
/// [`attr_setup`] because only stored triangles are sorted: the g-buffer's set-up of a triangle
/// binned by reference ([`attr_from_corners`], once per visible triangle of a tile) would
/// spend its four divisions for nothing.
#[inline]
pub fn depth_key(c: &Classified) -> f32 {
    let [v0, v1, v2] = c.v;
    (1.0 / v0.s.inv_w + 1.0 / v1.s.inv_w + 1.0 / v2.s.inv_w) / 3.0
}

/// [`attr_setup`] straight from the corners, for a triangle that already passed [`classify`]:
/// orientation and the planes only, the same values (the g-buffer pass calls this once per
/// visible triangle of a tile).
#[inline(always)]
pub fn attr_from_corners(v: [SetupVertex; 3], vp: &Viewport, src: u32) -> Option<TriAttr> {
    let [v0, mut v1, mut v2] = v;
    let area = (v1.s.x as i64 - v0.s.x as i64) * (v2.s.y as i64 - v0.s.y as i64)
        - (v2.s.x as i64 - v0.s.x as i64) * (v1.s.y as i64 - v0.s.y as i64);
    if area == 0 {
        return None;
    }
    let front = area < 0;
    if front {
        std::mem::swap(&mut v1, &mut v2);
    }
    let c = Classified {
        v: [v0, v1, v2],
        area: area.abs(),
        front,
        bbox: [0; 4],
    };
    let inv_one = 1.0 / vp.one as f32;
    let t = TriSetup {
        x_ref: vp.cx as f32 + v0.s.x as f32 * inv_one - 0.5,
        y_ref: vp.cy as f32 + v0.s.y as f32 * inv_one - 0.5,
        flags: vp.bits << 24,
        ..TriSetup::default()
    };
    Some(attr_setup(&c, &t, src))
}

#[cfg(any(test, feature = "oracle"))]
/// Sets up one triangle completely: [`classify`], [`raster_setup`] and [`attr_setup`].
/// `cull_back` drops back-facing triangles.
#[inline]
pub fn setup_triangle(
    v: [SetupVertex; 3],
    vp: &Viewport,
    cull_back: bool,
    src: u32,
    flags: u32,
) -> Result<(TriSetup, TriAttr), Rejected> {
    setup_stored(v, vp, cull_back, src, flags).map(|(t, a, _)| (t, a))
}

/// [`setup_triangle`] and the transparent pass's [`depth_key`]: the set-up of a triangle that
/// the front end stores (clipped, cut-out or transparent).
#[inline]
pub fn setup_stored(
    v: [SetupVertex; 3],
    vp: &Viewport,
    cull_back: bool,
    src: u32,
    flags: u32,
) -> Result<(TriSetup, TriAttr, f32), Rejected> {
    let c = classify(v, vp, cull_back)?;
    let t = raster_setup(&c, vp, flags);
    let a = attr_setup(&c, &t, src);
    Ok((t, a, depth_key(&c)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::front::setup::lanes::{attr_planes8, setup8, Corners8, SETUP_SMALL};
    use crate::simd::F8;

    /// A triangle from pixel-space corners (y down), depth and 1/w per corner.
    fn tri(p: [(f32, f32); 3], vp: &Viewport) -> [SetupVertex; 3] {
        let mut out = [SetupVertex::original(ScreenVertex::default(), 0); 3];
        for i in 0..3 {
            let s = ScreenVertex {
                x: ((p[i].0 - vp.cx as f32) * 256.0).round() as i32,
                y: ((p[i].1 - vp.cy as f32) * 256.0).round() as i32,
                z: 0.25 + 0.25 * i as f32,
                inv_w: 1.0,
            };
            out[i] = SetupVertex::original(s, i);
        }
        out
    }

    fn coverage(t: &TriSetup, w: i32, h: i32) -> Vec<(i32, i32)> {
        let mut v = Vec::new();
        for y in 0..h {
            for x in 0..w {
                if t.covers(x, y) {
                    v.push((x, y));
                }
            }
        }
        v
    }

    #[test]
    fn top_left_rule_on_edges_through_pixel_centres() {
        let vp = Viewport::new(8, 8);
        // A right triangle whose left edge (x = 2.5) and top edge (y = 2.5) pass through pixel
        // centres: samples on them are in; the hypotenuse x + y = 10 also runs through centres,
        // and as a right/bottom edge its samples are out.
        for order in [[0, 1, 2], [0, 2, 1]] {
            let p = [(2.5, 2.5), (7.5, 2.5), (2.5, 7.5)];
            let t = tri([p[order[0]], p[order[1]], p[order[2]]], &vp);
            let (s, _) = setup_triangle(t, &vp, false, 0, 0).unwrap();
            let cov = coverage(&s, 8, 8);
            for y in 0..8 {
                for x in 0..8 {
                    let (cx, cy) = (x as f32 + 0.5, y as f32 + 0.5);
                    let want = cx >= 2.5 && cy >= 2.5 && cx + cy < 10.0;
                    assert_eq!(cov.contains(&(x, y)), want, "pixel {x},{y} order {order:?}");
                }
            }
        }
    }

    #[test]
    fn shared_edge_covers_every_sample_once() {
        let vp = Viewport::new(16, 16);
        // A quad split along a diagonal through many pixel centres, both diagonals.
        let q = [(1.5, 1.5), (14.5, 1.5), (14.5, 14.5), (1.5, 14.5)];
        for diag in [[0, 1, 2, 0, 2, 3], [0, 1, 3, 1, 2, 3]] {
            let mut count = vec![0; 256];
            for k in 0..2 {
                let idx = &diag[k * 3..k * 3 + 3];
                let t = tri([q[idx[0]], q[idx[1]], q[idx[2]]], &vp);
                let (s, _) = setup_triangle(t, &vp, false, 0, 0).unwrap();
                for (x, y) in coverage(&s, 16, 16) {
                    count[(y * 16 + x) as usize] += 1;
                }
            }
            for y in 0..16 {
                for x in 0..16 {
                    let inside = (1..14).contains(&x) && (1..14).contains(&y);
                    let want = if inside { 1 } else { 0 };
                    assert_eq!(count[y * 16 + x], want, "pixel {x},{y}");
                }
            }
        }
    }

    #[test]
    fn degenerate_and_back_faces_are_rejected() {
        let vp = Viewport::new(8, 8);
        let line = tri([(1.0, 1.0), (4.0, 4.0), (6.0, 6.0)], &vp);
        assert_eq!(
            setup_triangle(line, &vp, false, 0, 0),
            Err(Rejected::Degenerate)
        );
        // Counter-clockwise on screen (y down): (1,1) -> (1,6) -> (6,1).
        let ccw = tri([(1.0, 1.0), (1.0, 6.0), (6.0, 1.0)], &vp);
        let (s, _) = setup_triangle(ccw, &vp, true, 0, 0).unwrap();
        assert!(s.flags & FLAG_FRONT != 0);
        let cw = tri([(1.0, 1.0), (6.0, 1.0), (1.0, 6.0)], &vp);
        assert_eq!(setup_triangle(cw, &vp, true, 0, 0), Err(Rejected::BackFace));
        let tiny = tri([(1.1, 1.1), (1.3, 1.1), (1.1, 1.3)], &vp);
        assert_eq!(
            setup_triangle(tiny, &vp, false, 0, 0),
            Err(Rejected::NoSamples)
        );
    }

    #[test]
    fn tiny_triangles_cover_a_centre_exactly_when_the_rasterizer_says_so() {
        // Corners on a grid of 1/4 pixel around a small target, so that many edges and corners
        // fall on pixel centres (the fill rule decides) and many boxes are clipped by the
        // target's edges; both orientations, and the coarsest sub-pixel grid.
        let mut rng = crate::xorshift64(0x2545_f491_4f6c_dd1d);
        let mut next = |n: i32| (rng() % n as u64) as i32;
        for bits in [8, 4] {
            let vp = Viewport::with_subpixel_bits(6, 5, bits);
            let one = vp.one;
            let (mut hit, mut miss) = (0, 0);
            for _ in 0..20_000 {
                let (bx, by) = (next(9) - 2, next(8) - 2);
                let v = [0, 1, 2].map(|i| {
                    let s = ScreenVertex {
                        x: (bx - vp.cx) * one + next(13) * one / 4,
                        y: (by - vp.cy) * one + next(13) * one / 4,
                        z: 0.5,
                        inv_w: 1.0,
                    };
                    SetupVertex::original(s, i)
                });
                let Ok(c) = classify(v, &vp, false) else {
                    continue;
                };
                let [x0, y0, x1, y1] = c.bbox;
                if x1 - x0 > 1 || y1 - y0 > 1 {
                    assert!(covers_a_centre(&c, &vp), "a larger box is not looked at");
                    continue;
                }
                let t = raster_setup(&c, &vp, 0);
                let want = (y0..=y1).any(|y| (x0..=x1).any(|x| t.covers(x, y)));
                assert_eq!(covers_a_centre(&c, &vp), want, "{v:?} bits {bits}");
                if want {
                    hit += 1;
                } else {
                    miss += 1;
                }
            }
            assert!(hit > 1000 && miss > 1000, "{hit} covering, {miss} not");
        }
    }

    /// Whether a corner of `t` lies [`SETUP_SMALL`] or more from corner 0 on some axis (the
    /// eight-lane set-ups leave such a triangle to the scalar code).
    fn beyond_setup_small(t: &[ScreenVertex; 3]) -> bool {
        t.iter().any(|a| {
            let (dx, dy) = (a.x - t[0].x, a.y - t[0].y);
            dx.abs() >= SETUP_SMALL || dy.abs() >= SETUP_SMALL
        })
    }

    /// The AVX2 tier's `avx()` prints as the portable tier's `got` does (bit for bit), where
    /// the CPU has AVX2.
    #[cfg(target_arch = "x86_64")]
    fn same_in_avx2<T: std::fmt::Debug>(got: &T, avx: impl FnOnce() -> T) {
        if crate::simd::has_avx2() {
            // SAFETY: `has_avx2()` returned true.
            let avx = unsafe { crate::simd::avx2::run(avx) };
            assert_eq!(format!("{avx:?}"), format!("{got:?}"), "AVX2 lanes");
        }
    }

    /// What `setup8` answers for lane `l`, through the public scalar set-up's shape: the lane's
    /// set-up and the occlusion bounds it was asked about, or `None` where it leaves the lane to
    /// the scalar code.
    fn lanes8<F: F8>(c: &Corners8, vp: &Viewport) -> [Option<(TriSetup, f32, [i32; 4])>; 8] {
        let mut asked = [None; 8];
        let s = setup8::<F>(c, 0xff, vp, f32::NEG_INFINITY, |l, zmin, bbox| {
            asked[l] = Some((zmin, bbox));
            false
        });
        std::array::from_fn(|l| {
            assert_eq!(s.handled(l), asked[l].is_some(), "lane {l}");
            let (zmin, bbox) = asked[l]?;
            Some((s.lane(l).expect("a lane nothing hid"), zmin, bbox))
        })
    }

    #[test]
    fn a_hidden_lane_is_not_set_up_and_the_others_are_unchanged() {
        let vp = Viewport::new(64, 48);
        let mut c = Corners8::default();
        for l in 0..8 {
            let x0 = (l as i32 * 5 - 20) * vp.one;
            for (k, (dx, dy)) in [(0, 0), (3, 1), (1, 4)].into_iter().enumerate() {
                let v = ScreenVertex {
                    x: x0 + dx * vp.one,
                    y: dy * vp.one - 3 * vp.one,
                    z: 0.1 * (l + k) as f32,
                    inv_w: 1.0,
                };
                c.set(k, l, &v);
            }
        }
        let all = setup8::<wide::f32x8>(&c, 0xff, &vp, f32::NEG_INFINITY, |_, _, _| false);
        let some = setup8::<wide::f32x8>(&c, 0xff, &vp, f32::NEG_INFINITY, |l, _, _| l % 3 == 1);
        let none = setup8::<wide::f32x8>(&c, 0xff, &vp, f32::NEG_INFINITY, |_, _, _| true);
        for l in 0..8 {
            assert!(all.handled(l) && some.handled(l) && none.handled(l));
            let want = all.lane(l).expect("nothing hidden");
            let got = some.lane(l);
            if l % 3 == 1 {
                assert_eq!(got, None, "lane {l} was hidden");
            } else {
                assert_eq!(format!("{got:?}"), format!("{:?}", Some(want)), "lane {l}");
            }
            assert_eq!(none.lane(l), None);
        }
        assert!(none.lanes.is_none(), "a batch hidden whole sets nothing up");
    }

    #[test]
    fn eight_lane_setup_equals_the_scalar_setup_to_the_bit() {
        let mut next = crate::xorshift64(0x9e37_79b9_7f4a_7c15u64);
        let (mut lanes, mut scalar) = (0, 0);
        for (w, h, bits, depth) in [
            (1920, 1080, 8, crate::front::viewport::DepthFormat::D32f),
            (301, 187, 4, crate::front::viewport::DepthFormat::D16),
            (64, 48, 6, crate::front::viewport::DepthFormat::D32fRev),
        ] {
            let mut vp = Viewport::with_subpixel_bits(w, h, bits).with_depth(depth, 0.1, 100.0);
            for round in 0..4000 {
                // Every other round with a multisampling margin, which widens the boxes.
                vp.sample_margin = if round % 2 == 0 { 0 } else { vp.one / 2 };
                let one = vp.one as i64;
                let mut c = Corners8::default();
                let mut tris = [[ScreenVertex::default(); 3]; 8];
                for (l, t) in tris.iter_mut().enumerate() {
                    // Sizes from a fraction of a pixel to beyond `SETUP_SMALL`, anywhere in the
                    // guard band (corners may lie off the target).
                    let extent = one << (next() % 10) as i64;
                    let band = (crate::limits::GUARD_BAND_PX as i64 - 300) * one;
                    let (ox, oy) = match round % 3 {
                        0 => (0, 0),
                        _ => ((next() as i64 % band), (next() as i64 % band)),
                    };
                    for (k, v) in t.iter_mut().enumerate() {
                        let z = (next() % 1000) as f32 / 999.0;
                        *v = ScreenVertex {
                            x: (ox + next() as i64 % extent) as i32,
                            y: (oy + next() as i64 % extent) as i32,
                            // Equal depths on some corners, signed zero among them.
                            z: if next() % 8 == 0 { -0.0 } else { z },
                            inv_w: 0.5 + z,
                        };
                        c.set(k, l, v);
                    }
                }
                let got = lanes8::<wide::f32x8>(&c, &vp);
                #[cfg(target_arch = "x86_64")]
                same_in_avx2(&got, || lanes8::<crate::simd::avx2::F>(&c, &vp));
                for (l, t) in tris.iter().enumerate() {
                    let v = [0, 1, 2].map(|k| SetupVertex::original(t[k], k));
                    let cl = classify_binned(v, &vp);
                    let far = beyond_setup_small(t);
                    let Some((got, zmin, bbox)) = got[l] else {
                        assert!(far, "lane {l} of {t:?} not set up");
                        scalar += 1;
                        continue;
                    };
                    assert!(!far, "{t:?}");
                    lanes += 1;
                    let want = raster_setup(&cl, &vp, 0);
                    // Bit for bit: `{:?}` tells -0.0 from 0.0 and prints every NaN alike.
                    assert_eq!(format!("{got:?}"), format!("{want:?}"), "{t:?} {vp:?}");
                    assert_eq!(bbox, cl.bbox);
                    assert_eq!(zmin, want.zmin, "{t:?}");
                }
            }
        }
        assert!(
            lanes > 50_000 && scalar > 5_000,
            "{lanes} in lanes, {scalar} scalar"
        );
    }

    /// `attr_planes8`'s lanes as `TriAttr`s (source `0`), or `None` where it leaves a lane to
    /// the scalar code.
    fn attr_lanes8<F: F8>(c: &Corners8, vp: &Viewport) -> [Option<TriAttr>; 8] {
        let p = attr_planes8::<F>(c, 0xff, vp);
        let a = |v: [F; 3]| v.map(F8::to_array);
        let (w, b1, b2) = (a(p.w), a(p.b1), a(p.b2));
        let (xr, yr) = (p.x_ref.to_array(), p.y_ref.to_array());
        let plane = |v: &[[f32; 8]; 3], l: usize| Plane {
            c: v[0][l],
            dx: v[1][l],
            dy: v[2][l],
        };
        std::array::from_fn(|l| {
            (p.live >> l & 1 != 0).then(|| TriAttr {
                src: 0,
                w: plane(&w, l),
                b1: plane(&b1, l),
                b2: plane(&b2, l),
                x_ref: xr[l],
                y_ref: yr[l],
            })
        })
    }

    #[test]
    fn eight_lane_attribute_planes_equal_the_scalar_ones_to_the_bit() {
        let mut next = crate::xorshift64(0x2545_f491_4f6c_dd1du64);
        let (mut lanes, mut scalar, mut flat) = (0, 0, 0);
        for (w, h, bits) in [(1920, 1080, 8), (301, 187, 4), (64, 48, 6)] {
            let vp = Viewport::with_subpixel_bits(w, h, bits);
            let one = vp.one as i64;
            for round in 0..3000 {
                let mut c = Corners8::default();
                let mut tris = [[ScreenVertex::default(); 3]; 8];
                for (l, t) in tris.iter_mut().enumerate() {
                    let extent = one << (next() % 10) as i64;
                    let band = (crate::limits::GUARD_BAND_PX as i64 - 300) * one;
                    let (ox, oy) = match round % 3 {
                        0 => (0, 0),
                        _ => ((next() as i64 % band), (next() as i64 % band)),
                    };
                    for k in 0..3 {
                        // Collinear corners in one lane: zero area.
                        let (x, y) = if l == 7 && k == 2 {
                            let (a, b) = (t[0], t[1]);
                            (2 * b.x as i64 - a.x as i64, 2 * b.y as i64 - a.y as i64)
                        } else {
                            (ox + next() as i64 % extent, oy + next() as i64 % extent)
                        };
                        let v = &mut t[k];
                        *v = ScreenVertex {
                            x: x as i32,
                            y: y as i32,
                            z: (next() % 1000) as f32 / 999.0,
                            inv_w: 0.01 + (next() % 4096) as f32 / 97.0,
                        };
                        c.set(k, l, v);
                    }
                }
                let got = attr_lanes8::<wide::f32x8>(&c, &vp);
                #[cfg(target_arch = "x86_64")]
                same_in_avx2(&got, || attr_lanes8::<crate::simd::avx2::F>(&c, &vp));
                for (l, t) in tris.iter().enumerate() {
                    let v = [0, 1, 2].map(|k| SetupVertex::original(t[k], k));
                    let want = attr_from_corners(v, &vp, 0);
                    let far = beyond_setup_small(t);
                    match got[l] {
                        Some(a) => {
                            lanes += 1;
                            // Bit for bit: `{:?}` tells -0.0 from 0.0.
                            assert_eq!(format!("{:?}", Some(a)), format!("{want:?}"), "{t:?}");
                        }
                        None if want.is_none() => flat += 1,
                        None => {
                            assert!(far, "lane {l} of {t:?} left to the scalar code");
                            scalar += 1;
                        }
                    }
                }
            }
        }
        assert!(
            lanes > 40_000 && scalar > 5_000 && flat > 1_000,
            "{lanes} in lanes, {scalar} scalar, {flat} without area"
        );
    }

    #[test]
    fn attributes_from_corners_equal_the_full_setup() {
        let vp = Viewport::new(64, 48);
        for p in [
            [(3.3, 2.1), (40.7, 9.9), (12.2, 44.0)],
            [(3.3, 2.1), (12.2, 44.0), (40.7, 9.9)],
        ] {
            let v = tri(p, &vp);
            let (_, full) = setup_triangle(v, &vp, false, 9, 0).unwrap();
            assert_eq!(attr_from_corners(v, &vp, 9), Some(full));
        }
    }

    #[test]
    fn planes_interpolate_vertex_values() {
        let vp = Viewport::new(16, 16);
        let t = tri([(0.5, 0.5), (10.5, 0.5), (0.5, 10.5)], &vp);
        let (s, a) = setup_triangle(t, &vp, false, 7, 0).unwrap();
        // At the vertices' pixel centres the depth plane gives the vertex depths.
        assert!((s.depth_at(0, 0) - 0.25).abs() < 1e-6);
        assert!((s.depth_at(10, 0) - 0.5).abs() < 1e-6);
        assert!((s.depth_at(0, 10) - 0.75).abs() < 1e-6);
        let (b, w) = a.weights(10, 0);
        assert!((b - Vec3::Y).abs().max_element() < 1e-6, "{b}");
        assert!((w - 1.0).abs() < 1e-6);
        assert_eq!(a.src, 7);
    }
}
