//! `tegula lights`: frame time against point-light count, forward and deferred shading
//! interleaved, as a markdown table and a chart with the crossover marked.

use std::path::PathBuf;
use std::time::Instant;

use clap::Args;
use tegula::{Encoding, Framebuffer, LoadOptions, Renderer};

use crate::chart;
use crate::common::{framed, load, median, options, Common, Progress, ShadingArg};

#[derive(Args)]
pub(crate) struct LightsArgs {
    /// OBJ file (loaded with its materials).
    model: PathBuf,
    /// Light counts to measure.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "1,4,16,64,256,1024,4096,10000"
    )]
    counts: Vec<usize>,
    /// Timed frames per count and method.
    #[arg(long, default_value_t = 5)]
    frames: usize,
    /// Vertical field of view in degrees.
    #[arg(long)]
    fov: Option<f32>,
    /// Write the chart here.
    #[arg(long, default_value = "lights.svg")]
    svg: PathBuf,
    #[command(flatten)]
    common: Common,
}

/// Runs the command.
pub(crate) fn lights(a: LightsArgs) -> tegula::Result<()> {
    tegula::validate_size(a.common.width, a.common.height)?;
    let base = load(&a.model, &LoadOptions::default())?;
    let mut camera = framed(&base, &a.common)?;
    if let Some(f) = a.fov {
        camera.fov_y_deg = f;
    }
    let b = base
        .bounds
        .ok_or_else(|| tegula::Error::InvalidParameter("empty scene".into()))?;
    let mut fb = Framebuffer::new(a.common.width, a.common.height, false)?;
    let mk = |sh: ShadingArg| {
        let c = Common {
            shading: sh,
            ..a.common.clone()
        };
        Renderer::new(options(&c, Encoding::Srgb))
    };
    let (mut def, mut fwd) = (mk(ShadingArg::Deferred)?, mk(ShadingArg::Forward)?);
    println!("| lights | deferred ms | forward ms | forward / deferred |");
    println!("|---:|---:|---:|---:|");
    let mut rows = vec![];
    let mut progress = Progress::new("lights", a.counts.len());
    for &n in &a.counts {
        let mut s = base.clone();
        s.lights.points =
            tegula::demo::scatter_lights(&b, n, b.radius() * a.common.light_radius, 1);
        let (mut td, mut tf) = (vec![], vec![]);
        def.render(&s, &camera, &mut fb)?;
        fwd.render(&s, &camera, &mut fb)?;
        for _ in 0..a.frames.max(1) {
            let t = Instant::now();
            def.render(&s, &camera, &mut fb)?;
            td.push(t.elapsed().as_secs_f64() * 1e3);
            let t = Instant::now();
            fwd.render(&s, &camera, &mut fb)?;
            tf.push(t.elapsed().as_secs_f64() * 1e3);
        }
        let (md, mf) = (median(td), median(tf));
        println!("| {n} | {md:.2} | {mf:.2} | {:.2} |", mf / md);
        progress.step(|| format!("count {n}: deferred {md:.2} ms, forward {mf:.2} ms"));
        rows.push((n as f64, md, mf));
    }
    // Crossover: where forward stops being faster, interpolated in log(count).
    let mut vlines = vec![];
    for w in rows.windows(2) {
        let (d0, d1) = (w[0].2 - w[0].1, w[1].2 - w[1].1);
        if d0 <= 0.0 && d1 > 0.0 {
            let f = d0 / (d0 - d1);
            let x = (w[0].0.ln() + f * (w[1].0.ln() - w[0].0.ln())).exp();
            vlines.push((x, format!("crossover ≈ {x:.0} lights")));
            println!("crossover: forward is faster below ~{x:.0} lights, deferred above");
        }
    }
    if vlines.is_empty() {
        let faster = if rows.iter().all(|r| r.2 > r.1) {
            "deferred"
        } else {
            "forward"
        };
        println!("no crossover in the measured range: {faster} is faster throughout");
    }
    let chart = chart::Chart {
        title: format!(
            "{}: frame time vs point lights ({}x{}, {} threads)",
            a.model
                .file_name()
                .map(|f| f.to_string_lossy().into_owned())
                .unwrap_or_default(),
            a.common.width,
            a.common.height,
            def.threads()
        ),
        x_label: "point lights".into(),
        y_label: "median frame time (ms)".into(),
        log_x: true,
        log_y: true,
        series: vec![
            chart::Series {
                name: "deferred".into(),
                color: "#1f77b4",
                style: chart::Style::Line,
                points: rows.iter().map(|r| (r.0, r.1, String::new())).collect(),
            },
            chart::Series {
                name: "forward".into(),
                color: "#d62728",
                style: chart::Style::Line,
                points: rows.iter().map(|r| (r.0, r.2, String::new())).collect(),
            },
        ],
        vlines,
    };
    let png = chart.write(&a.svg).map_err(|e| tegula::Error::Io {
        path: a.svg.clone(),
        source: e,
    })?;
    eprintln!(
        "tegula: chart written to {} and {}",
        a.svg.display(),
        png.display()
    );
    Ok(())
}
