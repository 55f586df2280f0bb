//! The viewport: clip space to window space (`x_w = (x/w + 1) · width/2`, y down, depth by
//! [`DepthFormat`]), snapped to fixed point; the clip outcodes and plane distances that the
//! vertex phase and the clipper share; and [`ScreenVertex`], a snapped window vertex.

use glam::{DVec4, Vec4};

use crate::limits::{GUARD_BAND_MARGIN_PX, GUARD_BAND_PX, SUBPIXEL_BITS};

/// How depth is computed and stored: the precision knob of the depth test.
///
/// Every format tests `LESS` on the value it stores (reversed-Z stores the negated value, so
/// nearer is still smaller); [`DepthFormat::to_window`] and [`DepthFormat::to_view_depth`]
/// convert stored values back.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum DepthFormat {
    /// 16-bit unsigned normalized: window depth rounded to `k / 65535` per sample.
    D16,
    /// 24-bit unsigned normalized: window depth rounded to `k / 16777215` per sample.
    D24,
    /// 32-bit float window depth `z_ndc / 2 + 1/2`, from the projection matrix (OpenGL's way).
    #[default]
    D32f,
    /// 32-bit float reversed-Z: `near · (far / w − 1) / (far − near)`, 1 at the near plane and
    /// 0 at the far plane, computed from `1/w`, so float precision grows towards the far plane
    /// where the projection compresses depth.
    D32fRev,
}

impl DepthFormat {
    /// The scale of an unsigned normalized format (`2^n − 1`), `None` for float formats.
    pub fn unorm_scale(self) -> Option<f32> {
        match self {
            DepthFormat::D16 => Some(65535.0),
            DepthFormat::D24 => Some(16_777_215.0),
            _ => None,
        }
    }

    /// The stored value of the far-plane clear.
    pub fn clear_value(self) -> f32 {
        match self {
            DepthFormat::D32fRev => 0.0,
            f => f.unorm_scale().unwrap_or(1.0),
        }
    }

    /// Standard window depth (0 at near, 1 at far) of a stored value.
    pub fn to_window(self, stored: f32) -> f64 {
        match self {
            DepthFormat::D32fRev => 1.0 + stored as f64,
            f => stored as f64 / f.unorm_scale().unwrap_or(1.0) as f64,
        }
    }

    /// Distance along the view axis of a stored value, for a camera with these planes.
    pub fn to_view_depth(self, stored: f32, near: f32, far: f32) -> f64 {
        let (n, f) = (near as f64, far as f64);
        match self {
            // -stored = n (f/w - 1) / (f - n)  =>  w = f n / (n - stored (f - n))
            DepthFormat::D32fRev => f * n / (n - stored as f64 * (f - n)),
            // window z = f (w - n) / ((f - n) w)  =>  w = f n / (f - z (f - n))
            _ => f * n / (f - self.to_window(stored).min(1.0) * (f - n)).max(f64::MIN_POSITIVE),
        }
    }

    /// Parses `d16`, `d24`, `d32f` or `d32f-rev`.
    pub fn parse(s: &str) -> Option<DepthFormat> {
        Some(match s {
            "d16" => DepthFormat::D16,
            "d24" => DepthFormat::D24,
            "d32f" => DepthFormat::D32f,
            "d32f-rev" => DepthFormat::D32fRev,
            _ => return None,
        })
    }

    /// The name [`DepthFormat::parse`] reads.
    pub fn name(self) -> &'static str {
        match self {
            DepthFormat::D16 => "d16",
            DepthFormat::D24 => "d24",
            DepthFormat::D32f => "d32f",
            DepthFormat::D32fRev => "d32f-rev",
        }
    }
}

/// The target's pixel grid and the guard band, as the vertex and setup stages need them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Viewport {
    /// Target width in pixels.
    pub width: u32,
    /// Target height in pixels.
    pub height: u32,
    /// Pixel column of the fixed-point origin (`width / 2`).
    pub cx: i32,
    /// Pixel row of the fixed-point origin (`height / 2`).
    pub cy: i32,
    /// Fractional bits of snapped coordinates (8 by default, see [`Viewport::with_subpixel_bits`]).
    pub bits: u32,
    /// One pixel in sub-pixel units, `1 << bits`.
    pub one: i32,
    /// How far (sub-pixel units) a sample may lie from its pixel's centre: pixel boxes grow by
    /// this much, so a multisampled triangle is binned wherever one of its samples may land.
    pub sample_margin: i32,
    /// How depth is stored.
    pub depth: DepthFormat,
    // Stored depth = zs · (z_clip / w) + zr / w + zo.
    pub(crate) zs: f32,
    pub(crate) zr: f32,
    pub(crate) zo: f32,
    pub(crate) sx: f32,
    pub(crate) ox: f32,
    pub(crate) sy: f32,
    pub(crate) oy: f32,
    /// Guard band in NDC units: x/y clip planes are `|x| <= gx * w`, `|y| <= gy * w`.
    pub gx: f32,
    /// See [`Viewport::gx`].
    pub gy: f32,
}

impl Viewport {
    /// The viewport of a `width × height` target (sizes already validated), with the default
    /// [`SUBPIXEL_BITS`].
    pub fn new(width: u32, height: u32) -> Viewport {
        Viewport::with_subpixel_bits(width, height, SUBPIXEL_BITS)
    }

    /// The viewport with `bits` fractional bits of sub-pixel precision (clamped to 1..=8).
    pub fn with_subpixel_bits(width: u32, height: u32, bits: u32) -> Viewport {
        let bits = bits.clamp(1, SUBPIXEL_BITS);
        let cx = (width / 2) as i32;
        let cy = (height / 2) as i32;
        let one = (1i32 << bits) as f32;
        let band = GUARD_BAND_PX as f32 - GUARD_BAND_MARGIN_PX;
        Viewport {
            width,
            height,
            cx,
            cy,
            bits,
            one: 1 << bits,
            sample_margin: 0,
            depth: DepthFormat::D32f,
            zs: 0.5,
            zr: 0.0,
            zo: 0.5,
            // window x - cx = ndc_x * W/2 + (W/2 - cx), in sub-pixels
            sx: width as f32 * 0.5 * one,
            ox: (width as f32 * 0.5 - cx as f32) * one,
            // window y grows downwards: y - cy = -ndc_y * H/2 + (H/2 - cy)
            sy: -(height as f32) * 0.5 * one,
            oy: (height as f32 * 0.5 - cy as f32) * one,
            gx: band / (width as f32 * 0.5),
            gy: band / (height as f32 * 0.5),
        }
    }

    /// This viewport storing depth in `format`, for a camera with these clip planes.
    pub fn with_depth(mut self, format: DepthFormat, near: f32, far: f32) -> Viewport {
        self.depth = format;
        (self.zs, self.zr, self.zo) = match format {
            DepthFormat::D32fRev => {
                let (n, f) = (near as f64, far as f64);
                let k = n / (f - n);
                (0.0, (-k * f) as f32, k as f32)
            }
            f => {
                let s = f.unorm_scale().unwrap_or(1.0);
                (0.5 * s, 0.0, 0.5 * s)
            }
        };
        self
    }

    /// This viewport with samples up to `margin` sub-pixel units away from pixel centres.
    pub fn with_sample_margin(mut self, margin: i32) -> Viewport {
        self.sample_margin = margin.max(0);
        self
    }

    /// Sub-pixel x of the centre of pixel column `px`.
    #[inline]
    pub fn center_x(&self, px: i32) -> i32 {
        (px - self.cx) * self.one + self.one / 2
    }

    /// Sub-pixel y of the centre of pixel row `py`.
    #[inline]
    pub fn center_y(&self, py: i32) -> i32 {
        (py - self.cy) * self.one + self.one / 2
    }

    /// Perspective divide, viewport transform and snapping of one clip-space vertex.
    ///
    /// Rounds to the nearest sub-pixel (ties to even). The clamp only matters for vertices
    /// outside the guard band, which clipping keeps away from set-up.
    #[inline(always)]
    pub fn project(&self, c: Vec4) -> ScreenVertex {
        let inv_w = 1.0 / c.w;
        let lim = (GUARD_BAND_PX * self.one) as f32;
        let x = round_even((c.x * inv_w * self.sx + self.ox).clamp(-lim, lim));
        let y = round_even((c.y * inv_w * self.sy + self.oy).clamp(-lim, lim));
        ScreenVertex {
            x: x as i32,
            y: y as i32,
            z: self.zs * (c.z * inv_w) + self.zr * inv_w + self.zo,
            inv_w,
        }
    }

    /// Projection of a vertex made by the clipper (f64 in, same snapping rules).
    #[inline]
    pub fn project64(&self, c: DVec4) -> ScreenVertex {
        let inv_w = 1.0 / c.w;
        let lim = (GUARD_BAND_PX * self.one) as f64;
        let x = round_even64((c.x * inv_w * self.sx as f64 + self.ox as f64).clamp(-lim, lim));
        let y = round_even64((c.y * inv_w * self.sy as f64 + self.oy as f64).clamp(-lim, lim));
        ScreenVertex {
            x: x as i32,
            y: y as i32,
            z: (self.zs as f64 * (c.z * inv_w) + self.zr as f64 * inv_w + self.zo as f64) as f32,
            inv_w: inv_w as f32,
        }
    }

    /// The outcode of a clip-space vertex: which planes it is outside of.
    #[inline(always)]
    pub fn outcode(&self, c: Vec4) -> u8 {
        if !c.is_finite() {
            return OUT_NONFINITE;
        }
        // f32 first: near and far distances are sums of two floats, whose rounded sign is
        // always the exact sign; a side distance `x ± g·w` has two roundings, so its f32 sign is
        // trusted only when the value is clear of the rounding error, else it is redone in f64.
        // The result equals `outcode64` bit for bit.
        let mut code = 0;
        if c.z + c.w < 0.0 {
            code |= OUT_NEAR;
        }
        if c.w - c.z < 0.0 {
            code |= OUT_FAR;
        }
        for (v, g, lo, hi) in [
            (c.x, self.gx, OUT_LEFT, OUT_RIGHT),
            (c.y, self.gy, OUT_BOTTOM, OUT_TOP),
        ] {
            let gw = g * c.w;
            let margin = gw.abs() * (1.0 / (1u32 << 22) as f32) + f32::MIN_POSITIVE;
            let (dl, dh) = (v + gw, gw - v);
            if dl.abs() <= margin || dh.abs() <= margin || !gw.is_finite() {
                return self.outcode64(c.as_dvec4());
            }
            if dl < 0.0 {
                code |= lo;
            }
            if dh < 0.0 {
                code |= hi;
            }
        }
        code
    }

    /// [`Viewport::outcode`] of f64 clip coordinates (the clipper's own type).
    #[inline]
    pub fn outcode64(&self, c: DVec4) -> u8 {
        if !c.is_finite() {
            return OUT_NONFINITE;
        }
        // The same expressions as the clipper's plane distances, so both agree on "inside".
        let mut code = 0;
        for (plane, bit) in [OUT_NEAR, OUT_FAR, OUT_LEFT, OUT_RIGHT, OUT_BOTTOM, OUT_TOP]
            .into_iter()
            .enumerate()
        {
            if crate::front::viewport::plane_distance(plane, c, self.gx as f64, self.gy as f64)
                < 0.0
            {
                code |= bit;
            }
        }
        code
    }
}

/// Rounds to the nearest integer, ties to even, for |x| <= 2^22 (adding and removing 1.5·2^23
/// leaves the rounding to the FPU's default mode; `round_ties_even` is a libm call on x86-64
/// without SSE4.1).
#[inline(always)]
pub(crate) fn round_even(x: f32) -> f32 {
    const M: f32 = 12582912.0; // 1.5 * 2^23
    (x + M) - M
}

/// [`round_even`] in f64, for |x| <= 2^51.
#[inline(always)]
pub(crate) fn round_even64(x: f64) -> f64 {
    const M: f64 = 6755399441055744.0; // 1.5 * 2^52
    (x + M) - M
}

/// Outside the near plane `z >= -w`.
pub const OUT_NEAR: u8 = 1;
/// Outside the far plane `z <= w`.
pub const OUT_FAR: u8 = 2;
/// Left of the guard band.
pub const OUT_LEFT: u8 = 4;
/// Right of the guard band.
pub const OUT_RIGHT: u8 = 8;
/// Below the guard band.
pub const OUT_BOTTOM: u8 = 16;
/// Above the guard band.
pub const OUT_TOP: u8 = 32;
/// A coordinate is NaN or infinite: the triangle is dropped.
pub const OUT_NONFINITE: u8 = 64;

/// A vertex after perspective divide and snapping.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C, align(16))]
pub struct ScreenVertex {
    /// Sub-pixel x relative to the viewport centre column ([`Viewport::cx`]).
    pub x: i32,
    /// Sub-pixel y relative to the viewport centre row, growing downwards.
    pub y: i32,
    /// Depth as the viewport's [`DepthFormat`] stores it (before the per-sample rounding of
    /// the unorm formats); window depth in [0, 1] for the default format.
    pub z: f32,
    /// `1 / w_clip`.
    pub inv_w: f32,
}

/// The planes in their fixed order: near, far, left, right, bottom, top. Signed distance,
/// inside when `>= 0`. The vertex phase's outcode is defined by the same expressions.
#[inline]
pub fn plane_distance(plane: usize, c: DVec4, gx: f64, gy: f64) -> f64 {
    match plane {
        0 => c.z + c.w,
        1 => c.w - c.z,
        2 => c.x + gx * c.w,
        3 => gx * c.w - c.x,
        4 => c.y + gy * c.w,
        _ => gy * c.w - c.y,
    }
}

/// Number of clip planes.
pub const PLANES: usize = 6;

/// The order the clipper applies the planes in: the guard-band sides first, near and far last, so
/// the near and far cuts (which put vertices exactly on their plane) are not moved by rounding.
pub const CLIP_ORDER: [usize; PLANES] = [2, 3, 4, 5, 0, 1];
