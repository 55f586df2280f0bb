//! tegula against Mesa llvmpipe on the SCENE_SPEC scene: the reference images in
//! `tests/data/llvmpipe/` were rendered once with `../shared/peers/llvmpipe` (see `make_refs.sh`).
//!
//! Thresholds (from the core-pipeline issue): coverage equal on >= 99.9% of pixels, colour within
//! ±2 levels on >= 99.5% of the pixels both cover. Known, explained differences: llvmpipe runs
//! OpenGL with a lower-left origin, so its fill rule is tegula's top-left rule mirrored in y:
//! pixel centres lying exactly on a horizontal edge go to the other triangle.

use crate::support;
use crate::support::*;

const W: u32 = 320;
const H: u32 = 180;

#[test]
fn matches_llvmpipe_on_shared_models() {
    let dir = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/llvmpipe");
    let list = std::fs::read_to_string(dir.join("models.txt")).unwrap();
    let (mut ran, mut committed_ran, mut skipped) = (0, 0, Vec::new());
    for line in list
        .lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with('#'))
    {
        let mut it = line.split_whitespace();
        let (name, rel) = (it.next().unwrap(), it.next().unwrap());
        let Some(model) = find_model(rel) else {
            skipped.push(name);
            continue;
        };
        let scene = load_spec(&model);
        let fb = render(&scene, &spec_camera(&scene), W, H, 2, 64);
        let (rw, rh, reference) = read_png(&dir.join(format!("{name}_{W}x{H}.png")));
        assert_eq!((rw, rh), (W, H));
        let covered = |p: &[u8; 4]| p[0] | p[1] | p[2] != 0;
        let (mut cov_diff, mut both, mut close) = (0usize, 0usize, 0usize);
        for (a, b) in fb.color.iter().zip(&reference) {
            match (covered(a), covered(b)) {
                (true, true) => {
                    both += 1;
                    if (0..3).all(|c| (a[c] as i32 - b[c] as i32).abs() <= 2) {
                        close += 1;
                    }
                }
                (false, false) => {}
                _ => cov_diff += 1,
            }
        }
        let n = (W * H) as f64;
        let cov_eq = 1.0 - cov_diff as f64 / n;
        let col = close as f64 / both.max(1) as f64;
        eprintln!("{name}: coverage equal {:.4}% ({cov_diff} px differ), colour ±2 on {:.4}% of {both} px", cov_eq * 100.0, col * 100.0);
        assert!(both > 0, "{name}: nothing covered");
        assert!(
            cov_eq >= 0.999,
            "{name}: coverage equal on only {:.4}%",
            cov_eq * 100.0
        );
        assert!(
            col >= 0.995,
            "{name}: colour within ±2 on only {:.4}%",
            col * 100.0
        );
        ran += 1;
        if support::committed_models().join(rel).is_file() {
            committed_ran += 1;
        }
    }
    if !skipped.is_empty() {
        eprintln!("skipped (models not found; set TEGULA_MODELS): {skipped:?}");
    }
    // The committed subset always runs, so this test can never pass by skipping everything.
    assert!(
        committed_ran >= 6,
        "only {committed_ran} committed models ran"
    );
    assert!(ran >= committed_ran);
}
