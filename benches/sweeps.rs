//! The stability sweeps as charts: `cargo bench --bench sweeps` writes `docs/sweep-*.svg`
//! (shown in the README) and prints the numbers. The functions are the ones
//! `tests/all/sweeps.rs` asserts on; the naive float rasterizer is the baseline.

#[path = "../src/bin/tegula/chart.rs"]
#[allow(dead_code, unused_imports)]
mod chart;
#[path = "../tests/all/support/mod.rs"]
mod support;

use chart::{Chart, Series, Style};
use support::sweeps::*;
use tegula::DepthFormat;

fn write(name: &str, c: Chart) {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("docs");
    let _ = std::fs::create_dir_all(&dir);
    let p = dir.join(name);
    let png = c.write(&p).expect("write chart");
    println!("wrote {} and {}", p.display(), png.display());
}

/// A sweep chart: log error axis, the given series.
fn sweep_chart(title: &str, x: &str, y: &str, log_x: bool, series: Vec<Series>) -> Chart {
    Chart {
        title: title.into(),
        x_label: x.into(),
        y_label: y.into(),
        log_x,
        log_y: true,
        series,
        vlines: vec![],
    }
}

/// The two series of a sweep: tegula's errors and the naive rasterizer's.
fn tegula_and_naive(t: Vec<(f64, f64)>, n: Vec<(f64, f64)>) -> Vec<Series> {
    vec![
        line("tegula", "#1f77b4", t),
        line("naive float", "#d62728", n),
    ]
}

fn line(name: &str, color: &'static str, points: Vec<(f64, f64)>) -> Series {
    Series {
        name: name.into(),
        color,
        style: Style::Line,
        points: points
            .into_iter()
            .map(|(x, y)| (x, y, String::new()))
            .collect(),
    }
}

fn main() {
    // Errors are plotted on log axes; a floor of 1e-4 stands for "none".
    let floor = |v: f64| v.max(1e-4);
    let total = (W * H) as f64;

    let cow = support::load_spec(&support::find_model("spot/cow.obj").expect("cow"));
    let cam = support::spec_camera(&cow);
    let (mut t, mut n) = (vec![], vec![]);
    println!("distance from origin | tegula changed px % | naive changed px %");
    for k in 0..=14 {
        let d = 10f64.powf(k as f64 / 2.0);
        let (a, b) = distance_error(&cow, &cam, d);
        println!("{d:e} | {:.3} | {:.3}", a * 100.0, b * 100.0);
        t.push((d, floor(a * 100.0)));
        n.push((d, floor(b * 100.0)));
    }
    write(
        "sweep-distance.svg",
        sweep_chart(
            "Distance from the origin, camera following (spot, 160x120)",
            "distance from the origin (units)",
            "pixels that change (%)",
            true,
            tegula_and_naive(t, n),
        ),
    );

    let (mut t, mut n) = (vec![], vec![]);
    println!("sliver aspect | centres | tegula holes+doubles | naive holes+doubles");
    for k in 0..=12 {
        let a = 10f64.powf(k as f64 / 2.0);
        let (c, x, y) = sliver_errors(a);
        println!("{a:e} | {c} | {x} | {y}");
        t.push((a, floor(100.0 * x as f64 / c as f64)));
        n.push((a, floor(100.0 * y as f64 / c as f64)));
    }
    write(
        "sweep-slivers.svg",
        sweep_chart(
            "Sliver fans: holes and double hits (4 orientations, 160x120)",
            "sliver aspect ratio",
            "pixel centres hit 0 or 2+ times (%)",
            true,
            tegula_and_naive(t, n),
        ),
    );

    let formats = [
        ("d16", Some(DepthFormat::D16), "#ff7f0e"),
        ("d24", Some(DepthFormat::D24), "#2ca02c"),
        ("d32f", Some(DepthFormat::D32f), "#9467bd"),
        ("d32f-rev", Some(DepthFormat::D32fRev), "#1f77b4"),
        ("naive f32", None, "#d62728"),
    ];
    let mut series = vec![];
    println!("near/far ratio | {}", formats.map(|f| f.0).join(" | "));
    let ratios: Vec<f64> = (0..=10).map(|k| 10f64.powf(2.0 + k as f64 / 2.0)).collect();
    let mut rows = vec![vec![]; formats.len()];
    for &r in &ratios {
        let v: Vec<f64> = formats
            .iter()
            .map(|f| 100.0 * zfight_pixels(r, f.1) as f64 / total)
            .collect();
        println!(
            "{r:e} | {}",
            v.iter()
                .map(|x| format!("{x:.2}"))
                .collect::<Vec<_>>()
                .join(" | ")
        );
        for (row, x) in rows.iter_mut().zip(&v) {
            row.push((r, floor(*x)));
        }
    }
    for (f, row) in formats.iter().zip(rows) {
        series.push(line(f.0, f.2, row));
    }
    write(
        "sweep-depth.svg",
        sweep_chart(
            "Surfaces 1e-4 apart at ~100 units: z-fighting by near/far ratio",
            "far / near",
            "pixels showing the wrong surface (%)",
            true,
            series,
        ),
    );

    let b = cow.bounds.expect("bounds");
    let bvh = tegula::Bvh::build(&cow);
    let (mut t, mut n) = (vec![], vec![]);
    println!("walk step | tegula wrong px | tegula non-finite | naive wrong px");
    for k in 0..=24 {
        let s = k as f32 / 24.0;
        let c = walk_camera(&b, s);
        let (x, nf, y) = near_plane_step(&cow, &bvh, &c);
        println!("{s:.3} | {x} | {nf} | {y}");
        t.push((s as f64, floor(100.0 * x as f64 / total)));
        n.push((s as f64, floor(100.0 * y as f64 / total)));
    }
    write(
        "sweep-near-plane.svg",
        sweep_chart(
            "Camera walking through spot across the near plane (vs ray caster)",
            "position along the walk (0 = outside, 1 = through)",
            "pixels wrong (%)",
            false,
            tegula_and_naive(t, n),
        ),
    );
}
