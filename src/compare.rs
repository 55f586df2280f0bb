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
        let psnr = if self.psnr_db.is_finite() {
            format!("{:.3}", self.psnr_db)
        } else {
            "null".into()
        };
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
        for ch in 0..3 {
            let d = a.color[i][ch] as f64 - b.color[i][ch] as f64;
            sq += d * d;
        }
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
    let mse = sq / (3 * n) as f64;
    c.psnr_db = if mse > 0.0 {
        10.0 * (255.0f64 * 255.0 / mse).log10()
    } else {
        f64::INFINITY
    };
    Ok(c)
}
