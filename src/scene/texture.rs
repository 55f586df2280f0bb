//! Texture sampling and colour encoding: nearest, bilinear and trilinear mip-mapped filtering
//! ([`Filter`]) with wrap-around addressing, sRGB decoding of colour texels, and the output
//! transfer functions.

use std::sync::OnceLock;

use glam::{Vec2, Vec4};

use crate::error::{invalid, Result};
use crate::limits;
use crate::simd::{F8, I8};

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
            *v = encode_srgb_exact(i as f32 / (ENCODE_STEPS - 1) as f32);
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
    use wide::f32x8;
    let load = |v: &[f32]| f32x8::new(v.try_into().unwrap_or([0.0; 8]));
    let covered = F8::cmp_gt(load(a), f32x8::ZERO).to_bits();
    encode8(Encoding::Linear, [load(r), load(g), load(b)], covered, bg)
}

/// `round(clamp(c, 0, 1) · 255)` per lane, as [`Encoding::Linear`] encodes. The clamped value
/// is in range for the plain truncation. A NaN lane gives 0: `clamp_num` keeps 0 for it where
/// the instructions are `maxps`/`minps`, and elsewhere `wide`'s truncation turns NaN into 0.
#[inline(always)]
fn unorm8<F: F8>(c: F) -> F::I {
    let c = c.clamp_num(F::splat(0.0), F::splat(1.0));
    (c * F::splat(255.0) + F::splat(0.5)).trunc_int_in_range()
}

/// [`Encoding::encode`] of 8 pixels: RGBA8 with alpha 255 where `covered` (a lane mask), `bg`
/// elsewhere. Linear encoding runs 8 lanes at once, with the scalar encoder's bytes.
#[inline(always)]
pub(crate) fn encode8<F: F8>(
    enc: Encoding,
    rgb: [F; 3],
    covered: F::I,
    bg: [u8; 4],
) -> [[u8; 4]; 8] {
    match enc {
        Encoding::Linear => pixels8(encode8_linear::<F>(rgb, covered, bg)),
        enc => {
            let m = covered.to_array();
            let [r, g, b] = [rgb[0].to_array(), rgb[1].to_array(), rgb[2].to_array()];
            std::array::from_fn(|l| {
                if m[l] != 0 {
                    [enc.encode(r[l]), enc.encode(g[l]), enc.encode(b[l]), 255]
                } else {
                    bg
                }
            })
        }
    }
}

/// [`encode8`] of linear grey pixels: the colour `(v, v, v)` per lane, with `v` encoded once,
/// as lanes of RGBA8 ([`pixels8`] makes them pixels).
#[inline(always)]
pub(crate) fn encode8_grey<F: F8>(v: F, covered: F::I, bg: [u8; 4]) -> F::I {
    let u = unorm8(v);
    pack8::<F>([u; 3], covered, u32::from_le_bytes(bg))
}

/// [`encode8`] of linear pixels as lanes of RGBA8 ([`pixels8`] makes them pixels).
#[inline(always)]
pub(crate) fn encode8_linear<F: F8>(rgb: [F; 3], covered: F::I, bg: [u8; 4]) -> F::I {
    let [r, g, b] = rgb;
    pack8::<F>(
        [unorm8(r), unorm8(g), unorm8(b)],
        covered,
        u32::from_le_bytes(bg),
    )
}

/// Encoded channels as lanes of RGBA8, alpha 255 where `covered`, `bg` elsewhere.
#[inline(always)]
fn pack8<F: F8>([r, g, b]: [F::I; 3], covered: F::I, bg: u32) -> F::I {
    let packed = r | g.shl::<8>() | b.shl::<16>() | F::I::splat(255 << 24);
    covered.blend(packed, F::I::splat(bg as i32))
}

/// Lanes of RGBA8 (red in the low byte) as pixels.
#[inline(always)]
pub(crate) fn pixels8<I: I8>(v: I) -> [[u8; 4]; 8] {
    v.to_array().map(|v| (v as u32).to_le_bytes())
}

/// How colour textures are looked up (the render option [`crate::RenderOptions::filter`]).
///
/// It applies to diffuse (`map_Kd`) textures only. The `map_d` cut-out alpha test stays
/// bilinear under every filter: it decides coverage, not colour, and must cut the same edge in
/// every renderer at every distance.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Filter {
    /// The texel whose square contains the coordinate.
    Nearest,
    /// Bilinear interpolation of the four nearest texels of the full-size image.
    #[default]
    Bilinear,
    /// Trilinear mip-mapping: bilinear in the two mip levels around the
    /// pixel's level of detail, blended linearly. Only minification differs from `Bilinear`.
    /// The ray caster has no screen-space derivatives and samples level 0 (it is the
    /// supersampled reference: many point-sampled rays per pixel are the ground truth for
    /// minification).
    Mip,
}

impl Filter {
    /// Every filter, in the order of their names.
    pub const ALL: [Filter; 3] = [Filter::Nearest, Filter::Bilinear, Filter::Mip];

    /// The filter called `name` (`nearest`, `bilinear` or `mip`, lower case), if any.
    pub fn parse(name: &str) -> Option<Filter> {
        Filter::ALL.into_iter().find(|f| f.name() == name)
    }

    /// The filter's name, as [`Filter::parse`] reads it.
    pub fn name(self) -> &'static str {
        match self {
            Filter::Nearest => "nearest",
            Filter::Bilinear => "bilinear",
            Filter::Mip => "mip",
        }
    }
}

/// One reduced level of a texture's mip chain (level 0, the full-size image, is the
/// [`Texture`] itself): RGBA8 texels, top row first, colour sRGB-encoded like the texture's.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MipLevel {
    /// Width in texels (at least 1).
    pub width: u32,
    /// Height in texels (at least 1).
    pub height: u32,
    /// `width * height` texels, row 0 = the image's top row.
    pub texels: Vec<[u8; 4]>,
}

/// A texture's mip levels 1.., built from its texels the first time they are needed.
#[derive(Clone, Default)]
pub(crate) struct MipCache(OnceLock<Vec<MipLevel>>);

impl MipCache {
    /// The levels of `t` (built now if this is the first call).
    #[inline]
    pub(crate) fn get(&self, t: &Texture) -> &[MipLevel] {
        self.0.get_or_init(|| build_mip_chain(t))
    }
}

impl std::fmt::Debug for MipCache {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.0.get() {
            Some(l) => write!(f, "MipCache({} levels)", l.len()),
            None => write!(f, "MipCache(not built)"),
        }
    }
}

/// Linear value → sRGB byte by the transfer function itself (the encoding table's entries; the
/// mip chain, built once, calls it directly).
fn encode_srgb_exact(c: f32) -> u8 {
    let c = if c.is_finite() {
        c.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let s = if c <= 0.0031308 {
        c * 12.92
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    };
    (s * 255.0).round().clamp(0.0, 255.0) as u8
}

/// Box-filter weights along one axis from `n` texels down to `m = max(1, n / 2)`: output texel
/// `i` covers source interval `[i·n/m, (i+1)·n/m)`, and each source texel weighs its overlap
/// with it (two halves when `n` is even; a partly covered third texel when `n` is odd).
fn box_weights(n: usize, m: usize) -> Vec<Vec<(usize, f32)>> {
    (0..m)
        .map(|i| {
            let (a, b) = ((i * n) as f64 / m as f64, ((i + 1) * n) as f64 / m as f64);
            let (j0, j1) = (a.floor() as usize, (b.ceil() as usize).min(n));
            (j0..j1)
                .filter_map(|j| {
                    let o = (b.min(j as f64 + 1.0) - a.max(j as f64)) / (b - a);
                    (o > 0.0).then_some((j, o as f32))
                })
                .collect()
        })
        .collect()
}

/// Levels 1.. of `t`'s mip chain down to 1×1: each level is `max(1, ⌊n/2⌋)` per axis, a box
/// filter of the level above averaged in linear colour (decoded from sRGB; alpha as stored),
/// then re-encoded. Each level is filtered from the previous one's unrounded values.
pub(crate) fn build_mip_chain(t: &Texture) -> Vec<MipLevel> {
    let lut = srgb_to_linear_table();
    let (mut w, mut h) = (t.width as usize, t.height as usize);
    if t.texels.len() != w * h {
        return Vec::new();
    }
    let mut cur: Vec<[f32; 4]> = t
        .texels
        .iter()
        .map(|&p| decode(lut, p).to_array())
        .collect();
    let mut levels = Vec::new();
    while w > 1 || h > 1 {
        let (nw, nh) = ((w / 2).max(1), (h / 2).max(1));
        let (wx, wy) = (box_weights(w, nw), box_weights(h, nh));
        // Horizontal pass, then vertical.
        let mut rows = vec![[0.0f32; 4]; nw * h];
        for y in 0..h {
            for (x, ws) in wx.iter().enumerate() {
                let mut acc = [0.0f32; 4];
                for &(j, wt) in ws {
                    let p = cur[y * w + j];
                    for k in 0..4 {
                        acc[k] += p[k] * wt;
                    }
                }
                rows[y * nw + x] = acc;
            }
        }
        let mut next = vec![[0.0f32; 4]; nw * nh];
        for (y, ws) in wy.iter().enumerate() {
            for x in 0..nw {
                let mut acc = [0.0f32; 4];
                for &(j, wt) in ws {
                    let p = rows[j * nw + x];
                    for k in 0..4 {
                        acc[k] += p[k] * wt;
                    }
                }
                next[y * nw + x] = acc;
            }
        }
        levels.push(MipLevel {
            width: nw as u32,
            height: nh as u32,
            texels: next
                .iter()
                .map(|p| {
                    [
                        encode_srgb_exact(p[0]),
                        encode_srgb_exact(p[1]),
                        encode_srgb_exact(p[2]),
                        (p[3].clamp(0.0, 1.0) * 255.0).round() as u8,
                    ]
                })
                .collect(),
        });
        (cur, w, h) = (next, nw, nh);
    }
    levels
}

/// Wraps a texel coordinate into `0..n` (it is at most one period outside).
#[inline(always)]
fn wrap(i: i64, n: i64) -> usize {
    if i < 0 {
        i + n
    } else if i >= n {
        i - n
    } else {
        i
    }
    .clamp(0, n - 1) as usize
}

/// Decodes one texel: colour from sRGB, alpha / 255.
#[inline(always)]
fn decode(lut: &[f32; 256], p: [u8; 4]) -> Vec4 {
    Vec4::new(
        lut[p[0] as usize],
        lut[p[1] as usize],
        lut[p[2] as usize],
        p[3] as f32 / 255.0,
    )
}

/// The bilinear lookup of [`sample_bilinear`] on any RGBA8 image of `width × height` texels.
#[inline(always)]
fn bilinear(width: u32, height: u32, texels: &[[u8; 4]], uv: Vec2) -> Vec4 {
    let uv = if uv.is_finite() { uv } else { Vec2::ZERO };
    let (w, h) = (width as i64, height as i64);
    // Texel centres at half-integers. `x - floor(x)` keeps huge coordinates in range (it may
    // round up to exactly 1, which the wrap below absorbs).
    let fu = uv.x - uv.x.floor();
    let fv = uv.y - uv.y.floor();
    let x = fu * width as f32 - 0.5;
    let y = (1.0 - fv) * height as f32 - 0.5;
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let (xi, yi) = (x0 as i64, y0 as i64);
    let (xa, xb) = (wrap(xi, w), wrap(xi + 1, w));
    let (ya, yb) = (wrap(yi, h), wrap(yi + 1, h));
    let wu = width as usize;
    let lut = srgb_to_linear_table();
    let fetch = |x: usize, y: usize| decode(lut, texels[y * wu + x]);
    let top = fetch(xa, ya).lerp(fetch(xb, ya), fx);
    let bottom = fetch(xa, yb).lerp(fetch(xb, yb), fx);
    top.lerp(bottom, fy)
}

/// Bilinear sample with wrap-around addressing at OBJ texture coordinates (`v = 0` is the
/// image's bottom row). Colour comes back linear (decoded from sRGB); alpha as stored / 255.
#[inline]
pub fn sample_bilinear(t: &Texture, uv: Vec2) -> Vec4 {
    bilinear(t.width, t.height, &t.texels, uv)
}

/// Nearest-texel sample with wrap-around addressing (texel `i` covers `u·width ∈ [i, i+1)`;
/// `v = 0` is the image's bottom row). Returns the texel's own value, decoded like
/// [`sample_bilinear`]'s.
pub fn sample_nearest(t: &Texture, uv: Vec2) -> Vec4 {
    let uv = if uv.is_finite() { uv } else { Vec2::ZERO };
    let (w, h) = (t.width as i64, t.height as i64);
    let fu = uv.x - uv.x.floor();
    let fv = uv.y - uv.y.floor();
    let x = wrap((fu * t.width as f32).floor() as i64, w);
    let y = wrap(((1.0 - fv) * t.height as f32).floor() as i64, h);
    decode(srgb_to_linear_table(), t.texels[y * t.width as usize + x])
}

/// Bilinear sample of mip level `l` (0 = the texture itself).
#[inline]
fn level_sample(t: &Texture, levels: &[MipLevel], l: usize, uv: Vec2) -> Vec4 {
    match l.checked_sub(1).and_then(|i| levels.get(i)) {
        Some(m) => bilinear(m.width, m.height, &m.texels, uv),
        None => sample_bilinear(t, uv),
    }
}

/// Trilinear mip-mapped sample at level of detail `lod` (log2 of the pixel's footprint in
/// texels of the full-size image, e.g. from `TriData::lod`): clamped to
/// `[0, levels − 1]`, then the bilinear samples of levels `⌊lod⌋` and `⌊lod⌋ + 1` blended
/// by its fraction. `lod ≤ 0` (magnification) or NaN is exactly [`sample_bilinear`]. The first
/// call on a texture builds its mip chain ([`Texture::mip_levels`]).
pub fn sample_mip(t: &Texture, uv: Vec2, lod: f32) -> Vec4 {
    if lod.is_nan() || lod <= 0.0 {
        return sample_bilinear(t, uv);
    }
    let levels = t.mip_levels();
    let lod = lod.min(levels.len() as f32);
    let l0 = lod.floor();
    let f = lod - l0;
    let l0 = l0 as usize;
    let a = level_sample(t, levels, l0, uv);
    if f > 0.0 && l0 < levels.len() {
        a.lerp(level_sample(t, levels, l0 + 1, uv), f)
    } else {
        a
    }
}

/// An 8-bit RGBA texture, stored top row first, colour channels sRGB-encoded.
///
/// Build it with [`Texture::new`]. Its mip chain is derived from
/// `texels` the first time it is needed (a [`crate::scene::texture::Filter::Mip`] frame) and kept with
/// the texture; after editing the fields of a texture that was rendered with mip-mapping, call
/// [`Texture::invalidate_mips`].
#[derive(Clone, Debug)]
pub struct Texture {
    /// Width in texels (at least 1).
    pub width: u32,
    /// Height in texels (at least 1).
    pub height: u32,
    /// `width * height` texels, RGBA, row 0 = the image's top row.
    pub texels: Vec<[u8; 4]>,
    /// Where it came from, for messages.
    pub name: String,
    /// Mip levels 1.., built on first use.
    mips: crate::scene::texture::MipCache,
}

impl Texture {
    /// Wraps texels; fails if the size does not match or is zero or too large.
    ///
    /// ```
    /// use tegula::glam::Vec3;
    /// use tegula::{Material, SceneBuilder, Texture};
    ///
    /// // A 2x2 checker (sRGB texels, row 0 at the top) as a material's diffuse map.
    /// let (w, k) = ([255, 255, 255, 255], [0, 0, 0, 255]);
    /// let checker = Texture::new(2, 2, vec![w, k, k, w], "checker")?;
    /// assert!(Texture::new(2, 2, vec![w], "short").is_err());
    /// let mut b = SceneBuilder::new();
    /// let tex = b.texture(checker);
    /// b.material(Material {
    ///     diffuse_map: Some(tex),
    ///     ..Material::diffuse("checkered", Vec3::ONE)
    /// });
    /// # Ok::<(), tegula::Error>(())
    /// ```
    pub fn new(width: u32, height: u32, texels: Vec<[u8; 4]>, name: &str) -> Result<Texture> {
        if width == 0 || height == 0 {
            return Err(invalid!("texture {name}: size {width}x{height} is empty"));
        }
        if width > limits::MAX_TEXTURE_DIM || height > limits::MAX_TEXTURE_DIM {
            return Err(invalid!(
                "texture {name}: {width}x{height} exceeds {}",
                limits::MAX_TEXTURE_DIM
            ));
        }
        if texels.len() != width as usize * height as usize {
            return Err(invalid!(
                "texture {name}: {} texels for {width}x{height}",
                texels.len()
            ));
        }
        Ok(Texture {
            width,
            height,
            texels,
            name: name.to_string(),
            mips: Default::default(),
        })
    }

    /// Mip levels 1.. down to 1×1 (level 0 is the texture itself): box-filtered in linear
    /// colour, for trilinear sampling. Built on the first call and kept (a clone
    /// copies it); empty for a 1×1 texture.
    pub(crate) fn mip_levels(&self) -> &[crate::scene::texture::MipLevel] {
        self.mips.get(self)
    }

    /// Drops the mip chain so that the next mip-mapped frame rebuilds it from the current
    /// texels (needed only after editing the fields of a texture already mip-mapped).
    pub fn invalidate_mips(&mut self) {
        self.mips = Default::default();
    }

    /// True when some texel's alpha is below 255 (so the texture can cut holes).
    pub fn has_alpha(&self) -> bool {
        self.texels.iter().any(|t| t[3] < 255)
    }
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

    fn lin(b: u8) -> f32 {
        srgb_to_linear_table()[b as usize]
    }

    #[test]
    fn filter_names_round_trip() {
        for f in Filter::ALL {
            assert_eq!(Filter::parse(f.name()), Some(f));
        }
        assert_eq!(Filter::parse("trilinear"), None);
        assert_eq!(Filter::parse("Mip"), None);
        assert_eq!(Filter::default(), Filter::Bilinear);
    }

    #[test]
    fn nearest_hits_texel_values_exactly() {
        // 3×2, each texel distinct; row 0 is the top (v near 1).
        let px: Vec<[u8; 4]> = (0..6u8)
            .map(|i| [i * 40, 255 - i * 40, i, 10 + i])
            .collect();
        let t = Texture::new(3, 2, px.clone(), "t").unwrap();
        for y in 0..2 {
            for x in 0..3 {
                let want = decode(srgb_to_linear_table(), px[y * 3 + x]);
                // Anywhere inside the texel's square, and one period away.
                for (ox, oy) in [(0.5, 0.5), (0.01, 0.99), (0.99, 0.01)] {
                    let u = (x as f32 + ox) / 3.0;
                    let v = 1.0 - (y as f32 + oy) / 2.0;
                    assert_eq!(
                        sample_nearest(&t, Vec2::new(u, v)),
                        want,
                        "{x},{y} {ox},{oy}"
                    );
                    assert_eq!(sample_nearest(&t, Vec2::new(u - 2.0, v + 1.0)), want);
                }
            }
        }
        // The exact alpha and colour bytes, not a blend of neighbours.
        let c = sample_nearest(&t, Vec2::new(0.5, 0.75));
        assert_eq!(c.w, 11.0 / 255.0);
        assert_eq!(c.x, lin(40));
        assert!(sample_nearest(&t, Vec2::new(f32::NAN, f32::INFINITY)).is_finite());
    }

    #[test]
    fn mip_level_one_of_a_checker_is_the_linear_average() {
        let (a, b) = ([255, 0, 20, 255], [0, 255, 230, 0]);
        let t = Texture::new(2, 2, vec![a, b, b, a], "c").unwrap();
        let levels = t.mip_levels();
        assert_eq!(levels.len(), 1);
        let l1 = &levels[0];
        assert_eq!((l1.width, l1.height), (1, 1));
        let got = decode(srgb_to_linear_table(), l1.texels[0]);
        for k in 0..3 {
            let want = (lin(a[k]) + lin(b[k])) / 2.0;
            // Within the re-encoding's rounding (half an sRGB step near 0.5 is < 0.003).
            assert!(
                (got[k] - want).abs() < 0.004,
                "channel {k}: {} vs {want}",
                got[k]
            );
        }
        // Averaging the sRGB bytes instead would give byte 128 for black/white (linear 0.216).
        assert_eq!(l1.texels[0][0], encode_srgb_exact(0.5));
        assert_ne!(l1.texels[0][0], 128);
        assert_eq!(l1.texels[0][3], 128);
        // Sampling the top level anywhere gives that average.
        let s = sample_mip(&t, Vec2::new(0.3, 0.9), 5.0);
        assert_eq!(s, got);
    }

    #[test]
    fn mip_chain_handles_odd_and_non_square_sizes() {
        let t = Texture::new(5, 3, vec![[200, 100, 50, 77]; 15], "odd").unwrap();
        let dims: Vec<(u32, u32)> = t.mip_levels().iter().map(|l| (l.width, l.height)).collect();
        assert_eq!(dims, vec![(2, 1), (1, 1)]);
        // The box weights sum to 1: a constant image stays constant.
        for l in t.mip_levels() {
            assert!(l.texels.iter().all(|&p| p == [200, 100, 50, 77]), "{l:?}");
        }
        // 5 texels → 2: each covers 2.5, the middle texel is shared half/half.
        let row: Vec<[u8; 4]> = [0u8, 0, 255, 255, 255]
            .iter()
            .map(|&v| [v, v, v, 255])
            .collect();
        let t = Texture::new(5, 1, row, "row").unwrap();
        let l1 = &t.mip_levels()[0];
        let v: Vec<f32> = l1.texels.iter().map(|&p| lin(p[0])).collect();
        assert!((v[0] - 0.2).abs() < 0.004 && v[1] == 1.0, "{v:?}");
        assert!(Texture::new(1, 1, vec![[1; 4]], "one")
            .unwrap()
            .mip_levels()
            .is_empty());
        let big = crate::scene::demo::checker(64, 8, [230, 230, 230], [20, 20, 20]);
        assert_eq!(big.mip_levels().len(), 6);
        assert_eq!(big.mip_levels()[5].texels.len(), 1);
    }

    #[test]
    fn mip_sampling_blends_levels_and_is_bilinear_when_magnified() {
        let t = crate::scene::demo::checker(16, 4, [255, 255, 255], [0, 0, 0]);
        for uv in [
            Vec2::new(0.1, 0.2),
            Vec2::new(0.77, 0.4),
            Vec2::new(-3.3, 9.1),
        ] {
            let bl = sample_bilinear(&t, uv);
            assert_eq!(sample_mip(&t, uv, 0.0), bl);
            assert_eq!(sample_mip(&t, uv, -2.5), bl);
            assert_eq!(sample_mip(&t, uv, f32::NAN), bl);
            // Past the last level: the 1×1 average; infinite LOD too.
            let top = sample_mip(&t, uv, 4.0);
            assert_eq!(sample_mip(&t, uv, 40.0), top);
            assert_eq!(sample_mip(&t, uv, f32::INFINITY), top);
            assert!((top.x - 0.5).abs() < 0.004);
            // Fractional LOD: the linear blend of the two levels around it.
            let (l1, l2) = (sample_mip(&t, uv, 1.0), sample_mip(&t, uv, 2.0));
            let mid = sample_mip(&t, uv, 1.25);
            assert!((mid - l1.lerp(l2, 0.25)).abs().max_element() < 1e-6);
        }
        // Level 1 of 16×16 with 4-texel cells is 8×8 with 2-texel cells: still a checker.
        let l1 = &t.mip_levels()[0];
        assert_eq!((l1.width, l1.height), (8, 8));
        assert_eq!(l1.texels[0][0], 255);
        assert_eq!(l1.texels[2][0], 0);
    }
}
