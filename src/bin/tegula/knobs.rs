//! `tegula chart`: speed against accuracy. Every knob setting of every model is timed and
//! measured against a supersampled ray-cast reference; the results go to a markdown table, JSON
//! lines and one chart per model and error axis with the Pareto front, and llvmpipe's point
//! when its runner is given.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use clap::Args;
use tegula::{
    reference_error, Bvh, Camera, DepthFormat, Encoding, Filter, Framebuffer, LoadOptions,
    ReferenceError, RenderOptions, Renderer, Shading,
};

use crate::chart;
use crate::common::{load, median, with_suffix, Progress};

// The command's arguments (`tegula chart --help`).
#[derive(Args)]
pub(crate) struct ChartArgs {
    /// OBJ models, or folders searched for `.obj` files (sub-folders included, in name order),
    /// each rendered as SCENE_SPEC.md prescribes (grey albedo, the spec's light).
    #[arg(long, value_name = "DIR|OBJ", num_args = 1..)]
    models: Vec<PathBuf>,
    /// Also render this model with its materials (textures) for the texture-filter settings.
    #[arg(long, value_name = "MODEL.obj")]
    textured: Option<PathBuf>,
    /// Output folder (created if missing): knobs.md, knobs.jsonl, the charts and llvmpipe's
    /// frames.
    #[arg(long, default_value = "chart", value_name = "DIR")]
    out: PathBuf,
    /// Reference rays per pixel along each axis (N×N stratified).
    #[arg(long, default_value_t = 8)]
    reference: u32,
    /// Timed frames per setting and round (the median is taken).
    #[arg(long, default_value_t = 7)]
    frames: usize,
    /// Interleaved rounds over all settings; the best round's median is reported.
    #[arg(long, default_value_t = 3)]
    rounds: usize,
    /// The llvmpipe runner, run as `RUNNER MODEL.obj W H FRAMES THREADS PREFIX` once per round
    /// for each --models model: it writes PREFIX.png and PREFIX.depth.f32 and prints JSON with
    /// "median_ms" on its last stdout line. Without it llvmpipe's points are skipped.
    #[arg(long, value_name = "RUNNER")]
    llvmpipe: Option<PathBuf>,
    /// Image width in pixels.
    #[arg(long, short = 'W', default_value_t = 640)]
    width: u32,
    /// Image height in pixels.
    #[arg(long, short = 'H', default_value_t = 360)]
    height: u32,
    /// Worker threads (0 = one per CPU).
    #[arg(long, default_value_t = 0)]
    threads: usize,
}

/// How deep `--models` folders are searched.
const MAX_FOLDER_DEPTH: usize = 8;

/// One point of the knob chart.
struct KnobPoint {
    setting: String,
    ms: f64,
    err: ReferenceError,
}

/// The settings the chart measures: the default, then each knob moved on its own, then the
/// combinations that matter. `textured` adds the texture filters.
fn knob_settings(textured: bool) -> Vec<(String, RenderOptions)> {
    let base = RenderOptions {
        encoding: Encoding::Linear,
        background: [0, 0, 0, 0],
        ..RenderOptions::default()
    };
    let mut v: Vec<(String, RenderOptions)> = vec![("default".into(), base.clone())];
    let mut add = |name: &str, f: &dyn Fn(&mut RenderOptions)| {
        let mut o = base.clone();
        f(&mut o);
        v.push((name.into(), o));
    };
    add("subpixel-bits 4", &|o| o.subpixel_bits = 4);
    add("depth d16", &|o| o.depth = DepthFormat::D16);
    add("depth d24", &|o| o.depth = DepthFormat::D24);
    add("depth d32f-rev", &|o| o.depth = DepthFormat::D32fRev);
    add("samples 4", &|o| o.samples = 4);
    add("samples 4 + bits 4", &|o| {
        o.samples = 4;
        o.subpixel_bits = 4
    });
    add("shading forward", &|o| o.shading = Shading::Forward);
    for t in [16, 32, 64, 128] {
        add(&format!("tile {t}"), &|o| o.tile_size = Some(t));
    }
    if textured {
        add("filter nearest", &|o| o.filter = Filter::Nearest);
        add("filter mip", &|o| o.filter = Filter::Mip);
        add("samples 4 + mip", &|o| {
            o.samples = 4;
            o.filter = Filter::Mip
        });
    }
    v
}

/// Runs the command.
pub(crate) fn knob_chart(a: ChartArgs) -> tegula::Result<()> {
    tegula::validate_size(a.width, a.height)?;
    let mut models: Vec<(PathBuf, bool)> = model_files(&a.models)?
        .into_iter()
        .map(|m| (m, false))
        .collect();
    if let Some(t) = &a.textured {
        models.push((t.clone(), true));
    }
    if models.is_empty() {
        return Err(tegula::Error::InvalidParameter(
            "no models: give --models DIR|OBJ... (or --textured MODEL.obj)".into(),
        ));
    }
    std::fs::create_dir_all(&a.out).map_err(|e| io_error(&a.out, e))?;
    let llvmpipe = match &a.llvmpipe {
        Some(runner) if runner.is_file() => Some(Llvmpipe {
            runner,
            width: a.width,
            height: a.height,
            frames: a.frames.max(1),
            threads: if a.threads == 0 {
                std::thread::available_parallelism().map_or(1, |n| n.get())
            } else {
                a.threads
            },
        }),
        Some(runner) => {
            return Err(tegula::Error::InvalidParameter(format!(
                "--llvmpipe {}: no such file",
                runner.display()
            )))
        }
        None => {
            eprintln!("tegula chart: no --llvmpipe runner given: llvmpipe's points are skipped");
            None
        }
    };
    let mut table = String::from(
        "| model | setting | median ms | colour RMSE | PSNR dB | coverage error | depth error (mean / p99, scene units) | Pareto front |\n|---|---|---:|---:|---:|---:|---:|---|\n",
    );
    let mut json = String::new();
    // Steps: each model's reference, its settings' first frames, and each round's settings
    // (and llvmpipe).
    let rounds = a.rounds.max(1);
    let steps = models
        .iter()
        .map(|(_, textured)| {
            let n = knob_settings(*textured).len();
            let lp = usize::from(llvmpipe.is_some() && !*textured);
            1 + n + rounds * (n + lp)
        })
        .sum();
    let mut progress = Progress::new("chart", steps);
    for (path, textured) in &models {
        let name = path
            .file_stem()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_default()
            + if *textured { " (materials)" } else { "" };
        // llvmpipe draws SCENE_SPEC scenes only: its harness knows the spec's shading alone.
        let lp = llvmpipe.as_ref().filter(|_| !*textured);
        let (points, lp_point) = measure(&a, path, *textured, &name, lp, &mut progress)?;
        let fronts = write_charts(&a, &name, &points, lp_point.as_ref())?;
        // One front per metric: colour, then depth.
        let rows = points
            .iter()
            .zip(fronts[0].iter().zip(&fronts[1]))
            .map(|(p, (&c, &d))| (p, c, d))
            .chain(lp_point.iter().map(|p| (p, false, false)));
        for (p, fc, fd) in rows {
            let mark = match (fc, fd) {
                (true, true) => "colour, depth",
                (true, false) => "colour",
                (false, true) => "depth",
                _ => "",
            };
            let _ = writeln!(
                table,
                "| {name} | {} | {:.2} | {:.3} | {:.2} | {:.2e} | {:.2e} / {:.2e} | {mark} |",
                p.setting,
                p.ms,
                p.err.rmse,
                p.err.psnr_db,
                p.err.coverage_error,
                p.err.depth_error,
                p.err.depth_error_p99,
            );
            let _ = writeln!(
                json,
                "{{\"model\":\"{name}\",\"setting\":\"{}\",\"median_ms\":{:.4},\"pareto_colour\":{fc},\"pareto_depth\":{fd},\"error\":{}}}",
                p.setting,
                p.ms,
                p.err.to_json()
            );
        }
    }
    let md = a.out.join("knobs.md");
    std::fs::write(&md, &table).map_err(|e| io_error(&md, e))?;
    let jl = a.out.join("knobs.jsonl");
    std::fs::write(&jl, &json).map_err(|e| io_error(&jl, e))?;
    print!("{table}");
    Ok(())
}

fn io_error(p: &Path, e: std::io::Error) -> tegula::Error {
    tegula::Error::Io {
        path: p.to_path_buf(),
        source: e,
    }
}

/// The `--models` arguments as OBJ files: files as given, folders searched for `.obj` files
/// (sorted by path, each file once).
fn model_files(args: &[PathBuf]) -> tegula::Result<Vec<PathBuf>> {
    let mut files: Vec<PathBuf> = Vec::new();
    for p in args {
        let meta = std::fs::metadata(p).map_err(|e| io_error(p, e))?;
        let found = if meta.is_dir() {
            let mut found = vec![];
            find_objs(p, MAX_FOLDER_DEPTH, &mut found).map_err(|e| io_error(p, e))?;
            if found.is_empty() {
                return Err(tegula::Error::InvalidParameter(format!(
                    "--models {}: no .obj file in the folder",
                    p.display()
                )));
            }
            found.sort();
            found
        } else {
            vec![p.clone()]
        };
        for f in found {
            if !files.contains(&f) {
                files.push(f);
            }
        }
    }
    Ok(files)
}

/// Appends the `.obj` files under `dir` to `out`, `depth` folder levels down at most.
fn find_objs(dir: &Path, depth: usize, out: &mut Vec<PathBuf>) -> std::io::Result<()> {
    for entry in std::fs::read_dir(dir)? {
        let path = entry?.path();
        if path.is_dir() {
            if depth > 0 {
                find_objs(&path, depth - 1, out)?;
            }
        } else if path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("obj"))
        {
            out.push(path);
        }
    }
    Ok(())
}

/// The llvmpipe runner of `--llvmpipe` and what it is run with.
struct Llvmpipe<'a> {
    runner: &'a Path,
    width: u32,
    height: u32,
    frames: usize,
    threads: usize,
}

impl Llvmpipe<'_> {
    /// Renders `model` to `prefix`.png and .depth.f32: the median frame time when the runner's
    /// last stdout line has one, and that line (or why there is none).
    fn run(&self, model: &Path, prefix: &Path) -> tegula::Result<(Option<f64>, String)> {
        let out = Command::new(self.runner)
            .arg(model)
            .args([
                self.width.to_string(),
                self.height.to_string(),
                self.frames.to_string(),
                self.threads.to_string(),
            ])
            .arg(prefix)
            .output()
            .map_err(|e| io_error(self.runner, e))?;
        let stdout = String::from_utf8_lossy(&out.stdout);
        let last = stdout.lines().last().unwrap_or("").to_string();
        let ms = last
            .split("\"median_ms\":")
            .nth(1)
            .and_then(|r| r.split([',', '}']).next())
            .and_then(|v| v.trim().parse::<f64>().ok());
        if ms.is_none() && !out.status.success() {
            let stderr = String::from_utf8_lossy(&out.stderr);
            let why = stderr.lines().last().unwrap_or("").to_string();
            return Ok((None, format!("{}: {why}", out.status)));
        }
        Ok((ms, last))
    }
}

/// Every setting of `knob_settings` on one model: its error against the reference and its
/// best round's median time, and llvmpipe's point when `lp` is given and it gave a result.
fn measure(
    a: &ChartArgs,
    path: &Path,
    textured: bool,
    name: &str,
    lp: Option<&Llvmpipe>,
    progress: &mut Progress,
) -> tegula::Result<(Vec<KnobPoint>, Option<KnobPoint>)> {
    let opts = if textured {
        LoadOptions::default()
    } else {
        LoadOptions::scene_spec()
    };
    let scene = load(path, &opts)?;
    let bounds = scene.bounds.ok_or_else(|| {
        tegula::Error::InvalidParameter(format!("{}: no finite vertex", path.display()))
    })?;
    let camera = Camera::frame(&bounds, None, None)?;
    eprintln!(
        "tegula chart: {name}: reference {0}x{0} rays per pixel",
        a.reference
    );
    let bvh = Bvh::build(&scene);
    let mut refr = Renderer::new(RenderOptions {
        threads: a.threads,
        encoding: Encoding::Linear,
        background: [0, 0, 0, 0],
        ..RenderOptions::default()
    })?;
    let mut reference = Framebuffer::new(a.width, a.height, false)?;
    let view = refr.reference_into(&scene, &bvh, &camera, reference.target(), a.reference)?;
    progress.step(|| format!("{name} reference {0}x{0} rays", a.reference));
    // Every setting's renderer and its first frame (the error is measured on it), then
    // `rounds` interleaved rounds of timed frames: the best round's median counts, so all
    // settings are timed in the same window of a noisy machine.
    let mut runs = vec![];
    let mut points: Vec<KnobPoint> = Vec::new();
    for (setting, mut o) in knob_settings(textured) {
        o.threads = a.threads;
        let mut r = Renderer::new(o.clone())?;
        let mut fb = Framebuffer::new(a.width, a.height, true)?;
        r.render(&scene, &camera, &mut fb)?;
        let err = reference_error(&fb, o.depth, &camera, &reference, &view)?;
        progress.step(|| format!("{name} {setting}: colour RMSE {:.3}", err.rmse));
        points.push(KnobPoint {
            setting,
            ms: f64::INFINITY,
            err,
        });
        runs.push((r, fb));
    }
    // llvmpipe runs once per round too.
    let lp_prefix = a.out.join(format!("llvmpipe-{}", name.replace(' ', "_")));
    let (mut lp_ms, mut lp_last) = (None::<f64>, String::new());
    let rounds = a.rounds.max(1);
    for round in 1..=rounds {
        if let Some(lp) = lp {
            let (ms, last) = lp.run(path, &lp_prefix)?;
            progress.step(|| match ms {
                Some(ms) => format!("{name} round {round}/{rounds}: llvmpipe {ms:.3} ms"),
                None => format!("{name} round {round}/{rounds}: llvmpipe, no result"),
            });
            lp_ms = match (lp_ms, ms) {
                (Some(a), Some(b)) => Some(a.min(b)),
                (a, b) => a.or(b),
            };
            lp_last = last;
        }
        for ((r, fb), p) in runs.iter_mut().zip(&mut points) {
            let mut t = vec![];
            for _ in 0..a.frames.max(1) {
                let t0 = Instant::now();
                r.render(&scene, &camera, fb)?;
                t.push(t0.elapsed().as_secs_f64() * 1e3);
            }
            let ms = median(t);
            p.ms = p.ms.min(ms);
            progress.step(|| format!("{name} round {round}/{rounds}: {} {ms:.3} ms", p.setting));
        }
    }
    for p in &points {
        eprintln!("  {}: {:.3} ms, {}", p.setting, p.ms, p.err.to_json());
    }
    if lp.is_none() {
        return Ok((points, None));
    }
    let png = with_suffix(&lp_prefix, ".png");
    let depth = with_suffix(&lp_prefix, ".depth.f32");
    let (Some(ms), Ok(mut fb)) = (lp_ms, Framebuffer::load(&png, Some(&depth))) else {
        eprintln!("  llvmpipe: no result ({lp_last})");
        return Ok((points, None));
    };
    // Coverage from depth (1.0 is the clear), as alpha like tegula's.
    if let Some(d) = fb.depth.clone() {
        for (c, d) in fb.color.iter_mut().zip(d) {
            c[3] = if d < 1.0 { 255 } else { 0 };
        }
    }
    let err = reference_error(&fb, DepthFormat::D32f, &camera, &reference, &view)?;
    eprintln!("  llvmpipe: {ms:.3} ms, {}", err.to_json());
    let lp_point = KnobPoint {
        setting: "llvmpipe".into(),
        ms,
        err,
    };
    Ok((points, Some(lp_point)))
}

/// Writes one chart per error metric (colour, then depth) of one model's points; returns each
/// metric's Pareto front, a flag per point.
fn write_charts(
    a: &ChartArgs,
    name: &str,
    points: &[KnobPoint],
    lp_point: Option<&KnobPoint>,
) -> tegula::Result<[Vec<bool>; 2]> {
    type Metric = fn(&ReferenceError) -> f64;
    let metrics: [(&str, &str, Metric, bool); 2] = [
        ("colour", "colour RMSE (8-bit levels)", |e| e.rmse, false),
        (
            "depth",
            "mean view-depth error (scene units)",
            |e| e.depth_error,
            true,
        ),
    ];
    let mut fronts = [vec![], vec![]];
    for ((key, label, metric, log_y), front_flags) in metrics.into_iter().zip(&mut fronts) {
        // Pareto front: no other setting is both at least as fast and at least as close,
        // and strictly better in one.
        let pareto: Vec<bool> = points
            .iter()
            .map(|p| {
                let (pe, qe) = (metric(&p.err), |q: &KnobPoint| metric(&q.err));
                !points
                    .iter()
                    .any(|q| q.ms <= p.ms && qe(q) <= pe && (q.ms < p.ms || qe(q) < pe))
            })
            .collect();
        let mut front: Vec<&KnobPoint> = points
            .iter()
            .zip(&pareto)
            .filter(|(_, &f)| f)
            .map(|(p, _)| p)
            .collect();
        front.sort_by(|a, b| a.ms.total_cmp(&b.ms));
        let floor = |v: f64| if log_y { v.max(1e-9) } else { v };
        let mut series = vec![
            chart::Series {
                name: "settings".into(),
                color: "#1f77b4",
                style: chart::Style::Points,
                points: points
                    .iter()
                    .map(|p| (p.ms, floor(metric(&p.err)), p.setting.clone()))
                    .collect(),
            },
            chart::Series {
                name: "Pareto front".into(),
                color: "#d62728",
                style: chart::Style::Line,
                points: front
                    .iter()
                    .map(|p| (p.ms, floor(metric(&p.err)), String::new()))
                    .collect(),
            },
        ];
        if let Some(p) = lp_point {
            series.push(chart::Series {
                name: "llvmpipe".into(),
                color: "#2ca02c",
                style: chart::Style::Points,
                points: vec![(p.ms, floor(metric(&p.err)), "llvmpipe".into())],
            });
        }
        let c = chart::Chart {
            title: format!(
                "{name}: time vs {key} error, {0}x{0}-ray reference ({1}x{2})",
                a.reference, a.width, a.height
            ),
            x_label: "median frame time (ms)".into(),
            y_label: label.into(),
            log_x: true,
            log_y,
            series,
            vlines: vec![],
        };
        let svg = a.out.join(format!(
            "knobs-{}-{key}.svg",
            name.replace([' ', '(', ')'], "")
        ));
        let png = c.write(&svg).map_err(|e| io_error(&svg, e))?;
        eprintln!(
            "tegula chart: wrote {} and {}",
            svg.display(),
            png.display()
        );
        *front_flags = pareto;
    }
    Ok(fronts)
}
