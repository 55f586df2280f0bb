//! Comparing two renders of the same scene: coverage mismatches classified the way dEQP's
//! triangle verifier does, depth error and colour PSNR.
//!
//! A pixel is *covered* when its depth is below 1 (the cleared far plane). Where the two
//! renders disagree on coverage, a pixel in the *partial* mask (its sample lies within the
//! snapping tolerance of an edge, see [`Renderer::partial_mask`](crate::Renderer::partial_mask))
//! may legitimately differ; anywhere else the mismatch is unexplained. Depth and colour are
//! compared where both cover, separately for partial and other pixels.

use crate::error::{invalid, Result};
use crate::target::Framebuffer;

/// The outcome of a comparison.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Comparison {
    /// Pixels compared.
    pub pixels: usize,
    /// Pixels covered in A / in B.
    pub covered: (usize, usize),
    /// Coverage mismatches on partial pixels (explained).
    pub partial_mismatches: usize,
    /// Coverage mismatches elsewhere (errors).
    pub unexplained_mismatches: usize,
    /// Pixels both cover.
    pub both: usize,
    /// Largest |depth A − depth B| where both cover and the pixel is not partial.
    pub max_depth_error: f64,
    /// Mean of the same.
    pub mean_depth_error: f64,
    /// Largest depth error including partial pixels (where a different surface may win).
    pub max_depth_error_all: f64,
    /// Pixels both cover, not partial, whose colour differs in any channel.
    pub colour_mismatches: usize,
    /// Largest channel difference on those pixels.
    pub max_colour_error: u8,
    /// PSNR of the colour over the whole image, dB (infinite when identical).
    pub psnr_db: f64,
}

impl Comparison {
    /// One-line JSON.
    pub fn to_json(&self) -> String {
        let psnr = json_db(self.psnr_db, 3);
        format!(
            "{{\"pixels\":{},\"covered_a\":{},\"covered_b\":{},\"partial_mismatches\":{},\"unexplained_mismatches\":{},\"both\":{},\"max_depth_error\":{:e},\"mean_depth_error\":{:e},\"max_depth_error_all\":{:e},\"colour_mismatches\":{},\"max_colour_error\":{},\"psnr_db\":{psnr}}}",
            self.pixels,
            self.covered.0,
            self.covered.1,
            self.partial_mismatches,
            self.unexplained_mismatches,
            self.both,
            self.max_depth_error,
            self.mean_depth_error,
            self.max_depth_error_all,
            self.colour_mismatches,
            self.max_colour_error,
        )
    }
}

/// Sum of the squared RGB differences of two pixels, in 8-bit levels.
fn rgb_squared_error(a: [u8; 4], b: [u8; 4]) -> f64 {
    (0..3).map(|ch| (a[ch] as f64 - b[ch] as f64).powi(2)).sum()
}

/// PSNR in dB of a mean squared error in 8-bit levels (infinite when it is 0).
fn psnr_db(mse: f64) -> f64 {
    if mse > 0.0 {
        10.0 * (255.0f64 * 255.0 / mse).log10()
    } else {
        f64::INFINITY
    }
}

/// A dB value for JSON: `null` when infinite.
fn json_db(v: f64, decimals: usize) -> String {
    if v.is_finite() {
        format!("{v:.decimals$}")
    } else {
        "null".into()
    }
}

/// Compares two framebuffers with depth; `partial` (if given) is the mask of pixels allowed to
/// differ in coverage.
pub fn compare(a: &Framebuffer, b: &Framebuffer, partial: Option<&[bool]>) -> Result<Comparison> {
    if (a.width, a.height) != (b.width, b.height) {
        return Err(invalid!(
            "sizes differ: {}x{} vs {}x{}",
            a.width,
            a.height,
            b.width,
            b.height
        ));
    }
    let (Some(da), Some(db)) = (a.depth.as_ref(), b.depth.as_ref()) else {
        return Err(invalid!("both renders need a depth buffer"));
    };
    let n = a.color.len();
    if let Some(p) = partial {
        if p.len() != n {
            return Err(invalid!(
                "partial mask has {} pixels, the images {n}",
                p.len()
            ));
        }
    }
    let mut c = Comparison {
        pixels: n,
        ..Comparison::default()
    };
    let (mut depth_sum, mut depth_n) = (0.0f64, 0usize);
    let mut sq = 0.0f64;
    for i in 0..n {
        let (ca, cb) = (da[i] < 1.0, db[i] < 1.0);
        let part = partial.is_some_and(|p| p[i]);
        c.covered.0 += ca as usize;
        c.covered.1 += cb as usize;
        sq += rgb_squared_error(a.color[i], b.color[i]);
        if ca != cb {
            if part {
                c.partial_mismatches += 1;
            } else {
                c.unexplained_mismatches += 1;
            }
            continue;
        }
        if !ca {
            continue;
        }
        c.both += 1;
        let de = (da[i] as f64 - db[i] as f64).abs();
        c.max_depth_error_all = c.max_depth_error_all.max(de);
        if part {
            continue;
        }
        c.max_depth_error = c.max_depth_error.max(de);
        depth_sum += de;
        depth_n += 1;
        let diff = (0..3)
            .map(|ch| a.color[i][ch].abs_diff(b.color[i][ch]))
            .max()
            .unwrap_or(0);
        if diff > 0 {
            c.colour_mismatches += 1;
            c.max_colour_error = c.max_colour_error.max(diff);
        }
    }
    c.mean_depth_error = if depth_n > 0 {
        depth_sum / depth_n as f64
    } else {
        0.0
    };
    c.psnr_db = psnr_db(sq / (3 * n) as f64);
    Ok(c)
}

/// A render's error against the supersampled ray-cast reference
/// ([`Renderer::reference_into`](crate::Renderer::reference_into)), both rendered over a
/// background with alpha 0 so that alpha carries coverage.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ReferenceError {
    /// Root mean square colour difference over all pixels and channels, in 8-bit levels.
    pub rmse: f64,
    /// The same as PSNR, dB (infinite when identical).
    pub psnr_db: f64,
    /// Mean |coverage − reference coverage| over all pixels (coverage = alpha / 255).
    pub coverage_error: f64,
    /// Pixels whose coverage is off by more than 1/8 of a pixel.
    pub coverage_pixels: usize,
    /// Mean |view depth − reference view depth| in scene units, over pixels fully covered in
    /// both (no silhouette inside).
    pub depth_error: f64,
    /// 99th percentile of the same.
    pub depth_error_p99: f64,
    /// Pixels in the depth statistics.
    pub depth_pixels: usize,
}

impl ReferenceError {
    /// One-line JSON.
    pub fn to_json(&self) -> String {
        let psnr = json_db(self.psnr_db, 4);
        format!(
            "{{\"rmse\":{:.5},\"psnr_db\":{psnr},\"coverage_error\":{:.6e},\"coverage_pixels\":{},\"depth_error\":{:.6e},\"depth_error_p99\":{:.6e},\"depth_pixels\":{}}}",
            self.rmse,
            self.coverage_error,
            self.coverage_pixels,
            self.depth_error,
            self.depth_error_p99,
            self.depth_pixels
        )
    }
}

/// Measures `img` (stored depth in `format`, seen through `camera`) against the reference
/// image and its centre-ray view depths.
pub fn reference_error(
    img: &Framebuffer,
    format: crate::DepthFormat,
    camera: &crate::Camera,
    reference: &Framebuffer,
    reference_view: &[f32],
) -> Result<ReferenceError> {
    let n = img.color.len();
    if (img.width, img.height) != (reference.width, reference.height) || reference_view.len() != n {
        return Err(invalid!("the render and the reference differ in size"));
    }
    let depth = img.depth.as_deref();
    let mut e = ReferenceError::default();
    let (mut sq, mut cov) = (0.0f64, 0.0f64);
    let mut depth_err = Vec::new();
    for i in 0..n {
        let (a, b) = (img.color[i], reference.color[i]);
        sq += rgb_squared_error(a, b);
        let dc = (a[3] as f64 - b[3] as f64).abs() / 255.0;
        cov += dc;
        if dc > 0.125 {
            e.coverage_pixels += 1;
        }
        if let Some(d) = depth {
            if a[3] == 255 && b[3] == 255 && reference_view[i].is_finite() {
                let w = format.to_view_depth(d[i], camera.near, camera.far);
                let err = (w - reference_view[i] as f64).abs();
                if err.is_finite() {
                    depth_err.push(err);
                }
            }
        }
    }
    let mse = sq / (3 * n.max(1)) as f64;
    e.rmse = mse.sqrt();
    e.psnr_db = psnr_db(mse);
    e.coverage_error = cov / n.max(1) as f64;
    e.depth_pixels = depth_err.len();
    if !depth_err.is_empty() {
        e.depth_error = depth_err.iter().sum::<f64>() / depth_err.len() as f64;
        depth_err.sort_by(f64::total_cmp);
        e.depth_error_p99 = depth_err[(depth_err.len() - 1) * 99 / 100];
    }
    Ok(e)
}
