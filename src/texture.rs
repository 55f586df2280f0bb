//! Texture sampling and colour encoding: bilinear filtering with wrap-around addressing, sRGB
//! decoding of colour texels, and the output transfer functions.

use crate::scene::Texture;
use glam::{Vec2, Vec4};
use std::sync::OnceLock;

/// sRGB-encoded byte → linear value.
pub fn srgb_to_linear_table() -> &'static [f32; 256] {
    static T: OnceLock<[f32; 256]> = OnceLock::new();
    T.get_or_init(|| {
        let mut t = [0.0; 256];
        for (i, v) in t.iter_mut().enumerate() {
            let c = i as f32 / 255.0;
            *v = if c <= 0.04045 {
                c / 12.92
            } else {
                ((c + 0.055) / 1.055).powf(2.4)
            };
        }
        t
    })
}

/// Entries of the linear → sRGB byte table (12 bits of linear input).
const ENCODE_STEPS: usize = 4096;

fn linear_to_srgb_table() -> &'static [u8; ENCODE_STEPS] {
    static T: OnceLock<[u8; ENCODE_STEPS]> = OnceLock::new();
    T.get_or_init(|| {
        let mut t = [0u8; ENCODE_STEPS];
        for (i, v) in t.iter_mut().enumerate() {
            let c = i as f32 / (ENCODE_STEPS - 1) as f32;
            let s = if c <= 0.0031308 {
                c * 12.92
            } else {
                1.055 * c.powf(1.0 / 2.4) - 0.055
            };
            *v = (s * 255.0).round().clamp(0.0, 255.0) as u8;
        }
        t
    })
}

/// How shaded colour becomes bytes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Encoding {
    /// `round(clamp(c, 0, 1) * 255)`, as `SCENE_SPEC.md` and OpenGL's unorm8 conversion do.
    #[default]
    Linear,
    /// The sRGB transfer function (through a 4096-entry table).
    Srgb,
}

impl Encoding {
    /// Decodes one byte back to a linear value (the inverse of [`Encoding::encode`] up to
    /// rounding).
    #[inline]
    pub fn decode(self, b: u8) -> f32 {
        match self {
            Encoding::Linear => b as f32 / 255.0,
            Encoding::Srgb => srgb_to_linear_table()[b as usize],
        }
    }

    /// Encodes one channel.
    #[inline]
    pub fn encode(self, c: f32) -> u8 {
        // NaN maps to 0 (`clamp` keeps NaN, `as u8` turns it into 0).
        let c = c.clamp(0.0, 1.0);
        match self {
            Encoding::Linear => (c * 255.0 + 0.5) as u8,
            Encoding::Srgb => linear_to_srgb_table()
                [(c * (ENCODE_STEPS - 1) as f32 + 0.5) as usize & (ENCODE_STEPS - 1)],
        }
    }
}

/// [`Encoding::Linear`]'s `encode` of 8 pixels from colour planes at once: RGBA8 with alpha
/// 255 where `a > 0`, `bg` elsewhere. The same bytes as the scalar encoder (`0.max(c)` maps NaN
/// to 0 as `clamp` + `as u8` do, truncating `c·255 + 0.5` is its rounding).
#[inline]
pub fn encode_linear8(r: &[f32], g: &[f32], b: &[f32], a: &[f32], bg: [u8; 4]) -> [[u8; 4]; 8] {
    use wide::{f32x8, i32x8, CmpGt};
    let load = |v: &[f32]| f32x8::new(v.try_into().unwrap_or([0.0; 8]));
    let e = |c: f32x8| {
        (f32x8::ZERO.max(c).min(f32x8::ONE) * f32x8::splat(255.0) + f32x8::splat(0.5)).trunc_int()
    };
    let packed: i32x8 =
        e(load(r)) | (e(load(g)) << 8) | (e(load(b)) << 16) | i32x8::splat(255 << 24);
    let covered: i32x8 = bytemuck::cast(load(a).cmp_gt(f32x8::ZERO));
    let out = covered
        .blend(packed, i32x8::splat(u32::from_le_bytes(bg) as i32))
        .to_array();
    out.map(|v| (v as u32).to_le_bytes())
}

/// Bilinear sample with wrap-around addressing at OBJ texture coordinates (`v = 0` is the
/// image's bottom row). Colour comes back linear (decoded from sRGB); alpha as stored / 255.
pub fn sample_bilinear(t: &Texture, uv: Vec2) -> Vec4 {
    let lut = srgb_to_linear_table();
    let uv = if uv.is_finite() { uv } else { Vec2::ZERO };
    let (w, h) = (t.width as i64, t.height as i64);
    // Texel centres at half-integers. `x - floor(x)` keeps huge coordinates in range (it may
    // round up to exactly 1, which the wrap below absorbs).
    let fu = uv.x - uv.x.floor();
    let fv = uv.y - uv.y.floor();
    let x = fu * t.width as f32 - 0.5;
    let y = (1.0 - fv) * t.height as f32 - 0.5;
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let wrap = |i: i64, n: i64| {
        if i < 0 {
            i + n
        } else if i >= n {
            i - n
        } else {
            i
        }
        .clamp(0, n - 1) as usize
    };
    let (xi, yi) = (x0 as i64, y0 as i64);
    let (xa, xb) = (wrap(xi, w), wrap(xi + 1, w));
    let (ya, yb) = (wrap(yi, h), wrap(yi + 1, h));
    let wu = t.width as usize;
    let fetch = |x: usize, y: usize| {
        let p = t.texels[y * wu + x];
        Vec4::new(
            lut[p[0] as usize],
            lut[p[1] as usize],
            lut[p[2] as usize],
            p[3] as f32 / 255.0,
        )
    };
    let top = fetch(xa, ya).lerp(fetch(xb, ya), fx);
    let bottom = fetch(xa, yb).lerp(fetch(xb, yb), fx);
    top.lerp(bottom, fy)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_encoding_rounds_like_unorm8() {
        assert_eq!(Encoding::Linear.encode(0.0), 0);
        assert_eq!(Encoding::Linear.encode(1.0), 255);
        assert_eq!(Encoding::Linear.encode(0.5), 128);
        assert_eq!(Encoding::Linear.encode(-3.0), 0);
        assert_eq!(Encoding::Linear.encode(f32::NAN), 0);
        assert_eq!(Encoding::Srgb.encode(1.0), 255);
        assert_eq!(Encoding::Srgb.encode(0.2158), 128);
        assert_eq!(Encoding::Srgb.encode(0.0), 0);
    }

    #[test]
    fn eight_lane_linear_encoding_matches_the_scalar_one() {
        let mut vals = vec![
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            -0.0,
            0.0,
            1.0,
            -1.0,
            2.0,
            1e30,
            -1e-30,
        ];
        for i in 0..=2550 {
            let c = i as f32 / 2550.0;
            vals.extend([c, c.next_up(), c.next_down(), (i as f32 + 0.5) / 255.0]);
        }
        vals.resize(vals.len().next_multiple_of(24), 0.5);
        let bg = [1, 2, 3, 4];
        for (k, w) in vals.chunks(24).enumerate() {
            let a: Vec<f32> = (0..8).map(|l| ((l + k) % 3) as f32 * 0.5).collect();
            let got = encode_linear8(&w[0..8], &w[8..16], &w[16..24], &a, bg);
            for l in 0..8 {
                let want = if a[l] > 0.0 {
                    [
                        Encoding::Linear.encode(w[l]),
                        Encoding::Linear.encode(w[8 + l]),
                        Encoding::Linear.encode(w[16 + l]),
                        255,
                    ]
                } else {
                    bg
                };
                assert_eq!(got[l], want, "{} {} {}", w[l], w[8 + l], w[16 + l]);
            }
        }
    }

    #[test]
    fn bilinear_hits_texel_centres_and_wraps() {
        let t = Texture::new(2, 1, vec![[0, 0, 0, 0], [255, 255, 255, 255]], "t").unwrap();
        // Centre of texel 0 is u = 0.25, of texel 1 u = 0.75.
        assert_eq!(sample_bilinear(&t, Vec2::new(0.25, 0.5)).x, 0.0);
        assert_eq!(sample_bilinear(&t, Vec2::new(0.75, 0.5)).x, 1.0);
        assert!((sample_bilinear(&t, Vec2::new(0.5, 0.5)).w - 0.5).abs() < 1e-6);
        // u = 0 lies between texel 1 (wrapped) and texel 0.
        assert!((sample_bilinear(&t, Vec2::new(0.0, 0.5)).w - 0.5).abs() < 1e-6);
        assert!((sample_bilinear(&t, Vec2::new(3.25, -7.5)).x).abs() < 1e-6);
        assert!(sample_bilinear(&t, Vec2::new(f32::NAN, 1e30)).is_finite());
    }
}
