//! `tegula bench`: the SCENE_SPEC.md peer scene rendered repeatedly and timed, one JSON line
//! on stdout; `--simd-sweep` times every SIMD level in one process.

use std::path::PathBuf;
use std::time::Instant;

use clap::Args;
use tegula::{Camera, Encoding, FrameStats, Framebuffer, LoadOptions, Renderer, Simd};

use crate::common::{add_lights, framed, load, median, options, with_suffix, Common, Drawer};

/// One sub-pixel: snapping moves a vertex by at most half of one, floating point by far less.
const PARTIAL_TOLERANCE_PX: f64 = 1.0 / 256.0;

#[derive(Args)]
pub(crate) struct BenchArgs {
    /// OBJ file.
    model: PathBuf,
    /// Timed frames.
    #[arg(long, default_value_t = 30)]
    frames: usize,
    /// Untimed warm-up frames.
    #[arg(long, default_value_t = 3)]
    warmup: usize,
    /// Write PREFIX.png and PREFIX.depth.f32 of the last frame.
    #[arg(long)]
    out: Option<PathBuf>,
    /// With --out, also write PREFIX.partial.png: pixels whose coverage depends on sub-pixel
    /// rounding (for `tegula compare`).
    #[arg(long)]
    partial_mask: bool,
    /// Load the model's MTL materials and textures (transparency included) instead of the
    /// spec's gray albedo.
    #[arg(long)]
    materials: bool,
    /// With --materials: draw every material opaque (to time the transparent pass).
    #[arg(long)]
    opaque: bool,
    /// Time every SIMD level this CPU has (--simd auto, avx2, baseline) in turns of 5 frames
    /// within this one process, so a slow spell of a shared host slows them alike; one JSON
    /// line per level.
    #[arg(long, conflicts_with = "out")]
    simd_sweep: bool,
    #[command(flatten)]
    common: Common,
}

/// Runs the command.
pub(crate) fn bench(a: BenchArgs) -> tegula::Result<()> {
    tegula::validate_size(a.common.width, a.common.height)?;
    if a.frames == 0 {
        return Err(tegula::Error::InvalidParameter(
            "--frames must be at least 1".into(),
        ));
    }
    let mut scene = load(
        &a.model,
        &LoadOptions {
            materials: a.materials,
        },
    )?;
    if a.opaque {
        for m in &mut scene.materials {
            m.opacity = 1.0;
        }
    }
    let camera = framed(&scene, &a.common)?;
    add_lights(&mut scene, &a.common)?;
    if a.simd_sweep {
        return simd_sweep(&a, &scene, &camera);
    }
    let mut r = Drawer::new(&a.common, Encoding::Linear, &scene)?;
    // Timed frames resolve colour only; depth is a readback (excluded by SCENE_SPEC.md, as
    // llvmpipe's glReadPixels is): one more frame with a depth target after timing writes it.
    let mut fb = Framebuffer::new(a.common.width, a.common.height, false)?;
    for _ in 0..a.warmup {
        r.draw(&scene, &camera, &mut fb)?;
    }
    let mut times = Vec::with_capacity(a.frames);
    let mut stats = Vec::with_capacity(a.frames);
    for _ in 0..a.frames {
        let t = Instant::now();
        let s = r.draw(&scene, &camera, &mut fb)?;
        times.push(t.elapsed().as_secs_f64() * 1e3);
        stats.push(s);
    }
    if let Some(p) = &a.out {
        let mut fb = Framebuffer::new(a.common.width, a.common.height, true)?;
        r.draw(&scene, &camera, &mut fb)?;
        fb.save_png(with_suffix(p, ".png"))?;
        fb.save_depth(with_suffix(p, ".depth.f32"))?;
        if a.partial_mask {
            let mut rr = Renderer::new(options(&a.common, Encoding::Linear))?;
            let mask =
                rr.partial_mask(&scene, &camera, fb.width, fb.height, PARTIAL_TOLERANCE_PX)?;
            tegula::save_mask(with_suffix(p, ".partial.png"), fb.width, fb.height, &mask)?;
        }
    }
    let min = times.iter().cloned().fold(f64::INFINITY, f64::min);
    let med = median(times.clone());
    let tile = stats.last().map_or(0, |s| s.tile_size);
    let stage = |f: &dyn Fn(&FrameStats) -> std::time::Duration| {
        median(stats.iter().map(|s| f(s).as_secs_f64() * 1e3).collect())
    };
    let tris = scene.triangle_count();
    eprintln!(
        "tegula {}: {tris} tris {}x{} threads={} tile={} frames={} median={med:.3} ms min={min:.3} ms",
        a.model.display(),
        fb.width,
        fb.height,
        r.r.threads(),
        tile,
        a.frames
    );
    let renderer = if r.bvh.is_some() {
        "tegula-raytrace"
    } else {
        "tegula"
    };
    println!(
        "{{\"renderer\":\"{renderer}\",\"tris\":{tris},\"width\":{},\"height\":{},\"frames\":{},\"median_ms\":{med:.4},\"min_ms\":{min:.4},\"mtris_per_s\":{:.4},\"threads\":{},\"tile\":{},\"vertex_ms\":{:.4},\"front_ms\":{:.4},\"light_ms\":{:.4},\"tile_ms\":{:.4},\"transparent_cpu_ms\":{:.4},\"setup_tris\":{},\"bin_entries\":{},\"depth_culled\":{},\"clipped\":{},\"no_samples\":{},\"uncovered\":{},\"gbuffer_bytes_per_px\":{},\"simd\":\"{}\",\"peak_rss_mb\":{:.1}}}",
        fb.width,
        fb.height,
        a.frames,
        tris as f64 / med / 1e3,
        r.r.threads(),
        tile,
        stage(&|s| s.vertex_time),
        stage(&|s| s.front_time),
        stage(&|s| s.light_time),
        stage(&|s| s.tile_time),
        stage(&|s| s.transparent_cpu_time),
        stats.last().map_or(0, |s| s.front.setup),
        stats.last().map_or(0, |s| s.front.bin_entries),
        stats.last().map_or(0, |s| s.depth_culled),
        stats.last().map_or(0, |s| s.front.clipped),
        stats.last().map_or(0, |s| s.front.no_samples),
        stats.last().map_or(0, |s| s.front.uncovered),
        stats.last().map_or(0, |s| s.gbuffer_bytes_per_pixel),
        a.common.simd.level().name(),
        peak_rss_mb(),
    );
    Ok(())
}

/// `bench --simd-sweep`: the distinct levels of `Simd::ALL` on this CPU, in turns of frames.
fn simd_sweep(a: &BenchArgs, scene: &tegula::Scene, camera: &Camera) -> tegula::Result<()> {
    let mut levels: Vec<Simd> = Vec::new();
    for s in Simd::ALL {
        if levels.iter().all(|l| l.level() != s.level()) {
            levels.push(s);
        }
    }
    let mut drawers = Vec::new();
    for &simd in &levels {
        let common = Common {
            simd,
            ..a.common.clone()
        };
        drawers.push(Drawer::new(&common, Encoding::Linear, scene)?);
    }
    let mut fb = Framebuffer::new(a.common.width, a.common.height, false)?;
    let mut times = vec![Vec::with_capacity(a.frames); drawers.len()];
    // Blocks of frames, each level's block after an untimed frame that brings its buffers
    // back into the caches: frame-by-frame turns measured cold caches instead (classroom's
    // frames doubled).
    const BLOCK: usize = 5;
    for d in &mut drawers {
        for _ in 0..a.warmup {
            d.draw(scene, camera, &mut fb)?;
        }
    }
    while times[0].len() < a.frames {
        for (d, t) in drawers.iter_mut().zip(&mut times) {
            d.draw(scene, camera, &mut fb)?;
            for _ in 0..BLOCK.min(a.frames - t.len()) {
                let start = Instant::now();
                d.draw(scene, camera, &mut fb)?;
                t.push(start.elapsed().as_secs_f64() * 1e3);
            }
        }
    }
    let base = median(times[0].clone());
    for (s, t) in levels.iter().zip(times) {
        let (med, min) = (
            median(t.clone()),
            t.iter().cloned().fold(f64::INFINITY, f64::min),
        );
        eprintln!(
            "tegula {} simd={}: median={med:.3} ms min={min:.3} ms ({:.3} of {})",
            a.model.display(),
            s.level().name(),
            med / base,
            levels[0].level().name()
        );
        println!(
            "{{\"renderer\":\"tegula\",\"simd\":\"{}\",\"frames\":{},\"threads\":{},\"median_ms\":{med:.4},\"min_ms\":{min:.4}}}",
            s.level().name(),
            a.frames,
            drawers[0].r.threads(),
        );
    }
    Ok(())
}

/// Peak resident set size of this process (Linux `VmHWM`), in MiB; 0 where unknown.
fn peak_rss_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines().find(|l| l.starts_with("VmHWM:")).and_then(|l| {
                l.split_whitespace()
                    .nth(1)
                    .and_then(|v| v.parse::<f64>().ok())
            })
        })
        .map_or(0.0, |kb| kb / 1024.0)
}
