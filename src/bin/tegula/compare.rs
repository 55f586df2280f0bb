//! `tegula compare`: two renders' coverage, depth and colour against each other.

use std::path::PathBuf;

use clap::Args;
use tegula::Framebuffer;

use crate::common::with_suffix;

#[derive(Args)]
pub(crate) struct CompareArgs {
    /// First render's prefix.
    a: PathBuf,
    /// Second render's prefix.
    b: PathBuf,
    /// Coverage mismatches outside partial pixels that are still accepted.
    #[arg(long, default_value_t = 0)]
    allow: usize,
}

/// Runs the command.
pub(crate) fn compare(a: CompareArgs) -> tegula::Result<()> {
    let load = |p: &PathBuf| {
        Framebuffer::load(with_suffix(p, ".png"), Some(&with_suffix(p, ".depth.f32")))
    };
    let (fa, fb) = (load(&a.a)?, load(&a.b)?);
    let mut mask: Option<Vec<bool>> = None;
    for p in [&a.a, &a.b] {
        let mp = with_suffix(p, ".partial.png");
        if mp.is_file() {
            let (w, h, m) = tegula::load_mask(&mp)?;
            if (w, h) != (fa.width, fa.height) {
                return Err(tegula::Error::InvalidParameter(format!(
                    "{}: mask size {w}x{h}",
                    mp.display()
                )));
            }
            mask = Some(match mask {
                None => m,
                Some(old) => old.iter().zip(&m).map(|(x, y)| *x || *y).collect(),
            });
        }
    }
    let c = tegula::compare(&fa, &fb, mask.as_deref())?;
    eprintln!(
        "tegula compare: {} px, covered {}/{}, coverage mismatches: {} partial, {} unexplained{}; depth error max {:.3e} mean {:.3e} (all pixels: max {:.3e}); colour: {} non-partial px differ (max {}), PSNR {:.2} dB",
        c.pixels,
        c.covered.0,
        c.covered.1,
        c.partial_mismatches,
        c.unexplained_mismatches,
        if mask.is_none() { " (no partial mask found)" } else { "" },
        c.max_depth_error,
        c.mean_depth_error,
        c.max_depth_error_all,
        c.colour_mismatches,
        c.max_colour_error,
        c.psnr_db
    );
    println!("{}", c.to_json());
    if c.unexplained_mismatches > a.allow {
        return Err(tegula::Error::InvalidParameter(format!(
            "{} unexplained coverage mismatches",
            c.unexplained_mismatches
        )));
    }
    Ok(())
}
