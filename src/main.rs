//! The `tegula` command line: `render` a model (or the built-in demo) to a PNG, `bench` the
//! peer scene of `SCENE_SPEC.md`.

mod chart;

use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use clap::{Args, Parser, Subcommand};
use tegula::glam::Vec3;
use tegula::{Camera, Encoding, Framebuffer, LoadOptions, RenderOptions, Renderer};

#[derive(Parser)]
#[command(
    name = "tegula",
    version,
    about = "A tile-based binning software rasterizer"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Render an OBJ model (with its MTL materials), or the built-in demo scene, to a PNG.
    Render(RenderArgs),
    /// Render the SCENE_SPEC.md peer benchmark scene repeatedly and time it.
    Bench(BenchArgs),
    /// Compare two renders (PREFIX.png + PREFIX.depth.f32): coverage mismatches split into
    /// partial (PREFIX.partial.png of either) and unexplained, depth error, colour PSNR. Exits 1
    /// when a mismatch is unexplained.
    Compare(CompareArgs),
    /// Frame time against point-light count, forward and deferred shading interleaved: prints a
    /// markdown table and writes an SVG chart with the crossover marked.
    Lights(LightsArgs),
    /// Speed against accuracy: renders models under every knob setting, measures median frame
    /// time and error against a supersampled ray-cast reference, writes a table, JSON lines and
    /// one SVG chart per model with the Pareto front (and llvmpipe's point when available).
    Chart(ChartArgs),
}

#[derive(Args)]
struct ChartArgs {
    /// OBJ models, rendered as SCENE_SPEC.md prescribes (default: a few of ../shared/models).
    models: Vec<PathBuf>,
    /// Also render this model with its materials (textures) for the texture-filter settings.
    #[arg(long)]
    textured: Option<PathBuf>,
    /// Output folder.
    #[arg(long, default_value = "chart")]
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
    /// The llvmpipe harness (../shared/peers/llvmpipe/run.sh; used when it and
    /// $PEERS_WORK/llvmpipe/lp_bench exist).
    #[arg(long)]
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

#[derive(Args)]
struct LightsArgs {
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

#[derive(Args)]
struct CompareArgs {
    /// First render's prefix.
    a: PathBuf,
    /// Second render's prefix.
    b: PathBuf,
    /// Coverage mismatches outside partial pixels that are still accepted.
    #[arg(long, default_value_t = 0)]
    allow: usize,
}

#[derive(Args, Clone)]
struct Common {
    /// Image width in pixels.
    #[arg(long, short = 'W', default_value_t = 1920)]
    width: u32,
    /// Image height in pixels.
    #[arg(long, short = 'H', default_value_t = 1080)]
    height: u32,
    /// Eye position x,y,z (default: auto-framed).
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    eye: Option<Vec3>,
    /// Target point x,y,z (default: the scene's centre).
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    target: Option<Vec3>,
    /// Worker threads (0 = one per CPU).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Tile edge in pixels (multiple of 8, 8..=128), or `auto`: 32 for scenes with fewer
    /// than 4 triangles per 32-pixel tile, else 64. Never changes the image.
    #[arg(long, default_value = "auto", value_parser = parse_tile)]
    tile: TileArg,
    /// Drop back faces (clockwise on screen).
    #[arg(long)]
    cull_back_faces: bool,
    /// Rasterize, or cast one primary ray per pixel (the accuracy reference).
    #[arg(long, value_enum, default_value_t = Method::Raster)]
    method: Method,
    /// Deferred (g-buffer, then lights per pixel) or forward (lights per fragment) shading.
    #[arg(long, value_enum, default_value_t = ShadingArg::Deferred)]
    shading: ShadingArg,
    /// Add N coloured point lights scattered over the scene's bounds (fixed seed).
    #[arg(long, default_value_t = 0)]
    lights: usize,
    /// Radius of the scattered lights, as a fraction of the scene's radius.
    #[arg(long, default_value_t = 0.2)]
    light_radius: f32,
    /// Fractional bits of snapped vertex coordinates (4 to 8).
    #[arg(long, default_value_t = tegula::limits::SUBPIXEL_BITS,
          value_parser = clap::value_parser!(u32).range(4..=8))]
    subpixel_bits: u32,
    /// Depth format: d16, d24 (unorm), d32f (float) or d32f-rev (float reversed-Z).
    #[arg(long, default_value = "d32f", value_parser = parse_depth)]
    depth: tegula::DepthFormat,
    /// Samples per pixel: 1, or 4 (rotated-grid MSAA, lit per sample).
    #[arg(long, default_value_t = 1, value_parser = parse_samples)]
    samples: u32,
    /// Texture filtering of diffuse maps: nearest, bilinear or mip.
    #[arg(long, default_value = "bilinear", value_parser = parse_filter)]
    filter: tegula::Filter,
    /// Every g-buffer channel whatever the scene needs (to measure the scene-driven layout).
    #[arg(long)]
    full_gbuffer: bool,
    /// Kernels: auto (the widest the CPU has, chosen at run time: AVX-512, else AVX2), avx2 (at
    /// most AVX2: for valgrind, which does not know AVX-512) or baseline (the build's
    /// compile-time SIMD, to measure dispatch). Same image either way.
    #[arg(long, default_value = "auto", value_parser = parse_simd)]
    simd: tegula::simd::Simd,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum ShadingArg {
    Deferred,
    Forward,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Method {
    Raster,
    Raytrace,
}

/// One way to draw frames: the rasterizer, or the ray caster with its BVH built once.
struct Drawer {
    r: Renderer,
    bvh: Option<tegula::Bvh>,
}

impl Drawer {
    fn new(c: &Common, encoding: Encoding, scene: &tegula::Scene) -> tegula::Result<Drawer> {
        let r = Renderer::new(options(c, encoding))?;
        let bvh = (c.method == Method::Raytrace).then(|| {
            let t = Instant::now();
            let b = tegula::Bvh::build(scene);
            eprintln!(
                "tegula: BVH over {} triangles built in {:.1} ms",
                scene.triangle_count(),
                t.elapsed().as_secs_f64() * 1e3
            );
            b
        });
        Ok(Drawer { r, bvh })
    }
    fn draw(
        &mut self,
        s: &tegula::Scene,
        cam: &Camera,
        fb: &mut Framebuffer,
    ) -> tegula::Result<tegula::FrameStats> {
        match &self.bvh {
            Some(b) => self.r.raytrace(s, b, cam, fb),
            None => self.r.render(s, cam, fb),
        }
    }
}

#[derive(Args)]
struct RenderArgs {
    /// OBJ file; without it the built-in demo scene is rendered.
    model: Option<PathBuf>,
    /// Output PNG.
    #[arg(short, long, default_value = "out.png")]
    output: PathBuf,
    /// Also write window depth as raw little-endian f32 to this file.
    #[arg(long)]
    depth_out: Option<PathBuf>,
    /// Vertical field of view in degrees.
    #[arg(long)]
    fov: Option<f32>,
    /// Write linear colour instead of sRGB.
    #[arg(long)]
    linear: bool,
    /// Ignore the model's materials (gray albedo 0.8, as SCENE_SPEC.md).
    #[arg(long)]
    no_materials: bool,
    #[command(flatten)]
    common: Common,
}

#[derive(Args)]
struct BenchArgs {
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

/// `--tile`: a size, or `auto` (`None`). A newtype, since clap reads an `Option` field as an
/// optional argument of the inner type.
#[derive(Clone, Copy, Debug)]
struct TileArg(Option<u32>);

fn parse_tile(s: &str) -> Result<TileArg, String> {
    if s == "auto" {
        return Ok(TileArg(None));
    }
    s.parse()
        .map(|t| TileArg(Some(t)))
        .map_err(|_| format!("tile size `{s}`: use a number of pixels or `auto`"))
}

fn parse_depth(s: &str) -> Result<tegula::DepthFormat, String> {
    tegula::DepthFormat::parse(s)
        .ok_or_else(|| format!("depth format `{s}`: use d16, d24, d32f or d32f-rev"))
}

fn parse_simd(s: &str) -> Result<tegula::simd::Simd, String> {
    tegula::simd::Simd::parse(s).ok_or_else(|| format!("simd `{s}`: use auto, avx2 or baseline"))
}

fn parse_filter(s: &str) -> Result<tegula::Filter, String> {
    tegula::Filter::parse(s).ok_or_else(|| format!("filter `{s}`: use nearest, bilinear or mip"))
}

fn parse_samples(s: &str) -> Result<u32, String> {
    match s {
        "1" => Ok(1),
        "4" => Ok(4),
        _ => Err(format!("{s} samples per pixel: use 1 or 4")),
    }
}

fn parse_vec3(s: &str) -> Result<Vec3, String> {
    let v: Vec<f32> = s
        .split([',', ' '])
        .filter(|t| !t.is_empty())
        .map(|t| t.parse::<f32>().map_err(|e| format!("`{t}`: {e}")))
        .collect::<Result<_, _>>()?;
    match v.as_slice() {
        [x, y, z] if v.iter().all(|c| c.is_finite()) => Ok(Vec3::new(*x, *y, *z)),
        _ => Err(format!("expected three finite numbers x,y,z, got `{s}`")),
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let r = match cli.cmd {
        Cmd::Render(a) => render(a),
        Cmd::Bench(a) => bench(a),
        Cmd::Compare(a) => compare(a),
        Cmd::Lights(a) => lights(a),
        Cmd::Chart(a) => knob_chart(a),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("tegula: error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn options(c: &Common, encoding: Encoding) -> RenderOptions {
    RenderOptions {
        threads: c.threads,
        tile_size: c.tile.0,
        cull_back_faces: c.cull_back_faces,
        encoding,
        shading: match c.shading {
            ShadingArg::Deferred => tegula::pipeline::Shading::Deferred,
            ShadingArg::Forward => tegula::pipeline::Shading::Forward,
        },
        subpixel_bits: c.subpixel_bits,
        depth: c.depth,
        samples: c.samples,
        filter: c.filter,
        full_gbuffer: c.full_gbuffer,
        simd: c.simd,
        ..RenderOptions::default()
    }
}

/// Adds the `--lights` point lights to a scene.
fn add_lights(scene: &mut tegula::Scene, c: &Common) -> tegula::Result<()> {
    if c.lights == 0 {
        return Ok(());
    }
    if c.lights > tegula::limits::MAX_POINT_LIGHTS {
        return Err(tegula::Error::InvalidParameter(format!(
            "--lights {} exceeds {}",
            c.lights,
            tegula::limits::MAX_POINT_LIGHTS
        )));
    }
    if !(c.light_radius.is_finite() && c.light_radius > 0.0) {
        return Err(tegula::Error::InvalidParameter(format!(
            "--light-radius {} must be > 0",
            c.light_radius
        )));
    }
    let b = scene.bounds.ok_or_else(|| {
        tegula::Error::InvalidParameter("no bounds to scatter lights over".into())
    })?;
    let r = b.radius() * c.light_radius;
    scene
        .lights
        .points
        .extend(tegula::demo::scatter_lights(&b, c.lights, r, 1));
    Ok(())
}

fn load(path: &PathBuf, opts: &LoadOptions) -> tegula::Result<tegula::Scene> {
    let loaded = tegula::load_obj(path, opts)?;
    for w in &loaded.warnings {
        eprintln!("tegula: warning: {w}");
    }
    Ok(loaded.scene)
}

fn framed(scene: &tegula::Scene, c: &Common) -> tegula::Result<Camera> {
    let bounds = scene.bounds.ok_or_else(|| {
        tegula::Error::InvalidParameter("the scene has no finite vertex to frame".into())
    })?;
    Camera::frame(&bounds, c.eye, c.target)
}

fn render(a: RenderArgs) -> tegula::Result<()> {
    tegula::target::validate_size(a.common.width, a.common.height)?;
    let (scene, mut camera) = match &a.model {
        None => {
            let (s, mut cam) = tegula::demo::demo_scene();
            if let Some(e) = a.common.eye {
                cam.eye = e;
            }
            if let Some(t) = a.common.target {
                cam.target = t;
            }
            (s, cam)
        }
        Some(p) => {
            let opts = LoadOptions {
                materials: !a.no_materials,
            };
            let s = load(p, &opts)?;
            let cam = framed(&s, &a.common)?;
            (s, cam)
        }
    };
    if let Some(f) = a.fov {
        camera.fov_y_deg = f;
    }
    let mut scene = scene;
    add_lights(&mut scene, &a.common)?;
    let enc = if a.linear {
        Encoding::Linear
    } else {
        Encoding::Srgb
    };
    let mut r = Drawer::new(&a.common, enc, &scene)?;
    let mut fb = Framebuffer::new(a.common.width, a.common.height, a.depth_out.is_some())?;
    let t = Instant::now();
    let stats = r.draw(&scene, &camera, &mut fb)?;
    let ms = t.elapsed().as_secs_f64() * 1e3;
    fb.save_png(&a.output)?;
    if let Some(d) = &a.depth_out {
        fb.save_depth(d)?;
    }
    eprintln!(
        "tegula: {} triangles ({} drawn after clipping/culling), {}x{} in {ms:.1} ms on {} threads -> {}",
        scene.triangle_count(),
        stats.front.setup,
        fb.width,
        fb.height,
        r.r.threads(),
        a.output.display()
    );
    Ok(())
}

/// One sub-pixel: snapping moves a vertex by at most half of one, floating point by far less.
const PARTIAL_TOLERANCE_PX: f64 = 1.0 / 256.0;

fn with_suffix(p: &std::path::Path, suffix: &str) -> PathBuf {
    let mut s = p.as_os_str().to_os_string();
    s.push(suffix);
    PathBuf::from(s)
}

fn compare(a: CompareArgs) -> tegula::Result<()> {
    let load = |p: &PathBuf| {
        Framebuffer::load(with_suffix(p, ".png"), Some(&with_suffix(p, ".depth.f32")))
    };
    let (fa, fb) = (load(&a.a)?, load(&a.b)?);
    let mut mask: Option<Vec<bool>> = None;
    for p in [&a.a, &a.b] {
        let mp = with_suffix(p, ".partial.png");
        if mp.is_file() {
            let (w, h, m) = tegula::target::load_mask(&mp)?;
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
    let c = tegula::compare::compare(&fa, &fb, mask.as_deref())?;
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

fn bench(a: BenchArgs) -> tegula::Result<()> {
    tegula::target::validate_size(a.common.width, a.common.height)?;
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
            tegula::target::save_mask(with_suffix(p, ".partial.png"), fb.width, fb.height, &mask)?;
        }
    }
    let min = times.iter().cloned().fold(f64::INFINITY, f64::min);
    let med = median(times.clone());
    let tile = stats.last().map_or(0, |s| s.tile_size);
    let stage = |f: &dyn Fn(&tegula::FrameStats) -> std::time::Duration| {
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
    let mut levels: Vec<tegula::simd::Simd> = Vec::new();
    for s in tegula::simd::Simd::ALL {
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

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn lights(a: LightsArgs) -> tegula::Result<()> {
    tegula::target::validate_size(a.common.width, a.common.height)?;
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

/// One point of the knob chart.
struct KnobPoint {
    setting: String,
    ms: f64,
    err: tegula::compare::ReferenceError,
}

/// The settings the chart measures: the default, then each knob moved on its own, then the
/// combinations that matter. `textured` adds the texture filters.
fn knob_settings(textured: bool) -> Vec<(String, RenderOptions)> {
    use tegula::pipeline::Shading;
    use tegula::DepthFormat;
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
        add("filter nearest", &|o| o.filter = tegula::Filter::Nearest);
        add("filter mip", &|o| o.filter = tegula::Filter::Mip);
        add("samples 4 + mip", &|o| {
            o.samples = 4;
            o.filter = tegula::Filter::Mip
        });
    }
    v
}

fn knob_chart(a: ChartArgs) -> tegula::Result<()> {
    tegula::target::validate_size(a.width, a.height)?;
    let shared = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared");
    let mut models: Vec<(PathBuf, bool)> = a.models.iter().map(|m| (m.clone(), false)).collect();
    if models.is_empty() {
        for m in [
            "stanford_bunny/stanford-bunny.obj",
            "spot/cow.obj",
            "living_room/living_room.obj",
        ] {
            let p = shared.join("models").join(m);
            if p.is_file() {
                models.push((p, false));
            }
        }
    }
    if let Some(t) = &a.textured {
        models.push((t.clone(), true));
    }
    if models.is_empty() {
        return Err(tegula::Error::InvalidParameter(
            "no models given and none found in ../shared/models".into(),
        ));
    }
    let io = |p: &PathBuf, e: std::io::Error| tegula::Error::Io {
        path: p.clone(),
        source: e,
    };
    std::fs::create_dir_all(&a.out).map_err(|e| io(&a.out, e))?;
    let lp_run = a
        .llvmpipe
        .clone()
        .unwrap_or_else(|| shared.join("peers/llvmpipe/run.sh"));
    let work = std::env::var("PEERS_WORK").unwrap_or_else(|_| "/tmp/tegula-peers".into());
    let have_lp = lp_run.is_file() && PathBuf::from(&work).join("llvmpipe/lp_bench").is_file();
    let mut table = String::from(
        "| model | setting | median ms | colour RMSE | PSNR dB | coverage error | depth error (mean / p99, scene units) | Pareto front |\n|---|---|---:|---:|---:|---:|---:|---|\n",
    );
    let mut json = String::new();
    for (path, textured) in &models {
        let opts = if *textured {
            LoadOptions::default()
        } else {
            LoadOptions::scene_spec()
        };
        let scene = load(path, &opts)?;
        let bounds = scene.bounds.ok_or_else(|| {
            tegula::Error::InvalidParameter(format!("{}: no finite vertex", path.display()))
        })?;
        let camera = Camera::frame(&bounds, None, None)?;
        let name = path
            .file_stem()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_default()
            + if *textured { " (materials)" } else { "" };
        eprintln!(
            "tegula chart: {name}: reference {0}x{0} rays per pixel",
            a.reference
        );
        let bvh = tegula::Bvh::build(&scene);
        let mut refr = Renderer::new(RenderOptions {
            threads: a.threads,
            encoding: Encoding::Linear,
            background: [0, 0, 0, 0],
            ..RenderOptions::default()
        })?;
        let mut reference = Framebuffer::new(a.width, a.height, false)?;
        let view = refr.reference_into(&scene, &bvh, &camera, reference.target(), a.reference)?;
        // Every setting's renderer and its first frame (the error is measured on it), then
        // `rounds` interleaved rounds of timed frames: the best round's median counts, so all
        // settings are timed in the same window of a noisy machine.
        let mut runs = vec![];
        let mut points: Vec<KnobPoint> = Vec::new();
        for (setting, mut o) in knob_settings(*textured) {
            o.threads = a.threads;
            let mut r = Renderer::new(o.clone())?;
            let mut fb = Framebuffer::new(a.width, a.height, true)?;
            r.render(&scene, &camera, &mut fb)?;
            let err = tegula::compare::reference_error(&fb, o.depth, &camera, &reference, &view)?;
            points.push(KnobPoint {
                setting,
                ms: f64::INFINITY,
                err,
            });
            runs.push((r, fb));
        }
        // llvmpipe (SCENE_SPEC scenes only: the harness draws the spec's shading) runs once
        // per round too; its harness reports the median frame time on its last stdout line.
        let use_lp = have_lp && !*textured;
        let lp_prefix = a.out.join(format!("llvmpipe-{}", name.replace(' ', "_")));
        let lp_threads = if a.threads == 0 {
            std::thread::available_parallelism().map_or(1, |n| n.get())
        } else {
            a.threads
        };
        let run_lp = || -> tegula::Result<(Option<f64>, String)> {
            let out = std::process::Command::new(&lp_run)
                .arg(path)
                .args([
                    a.width.to_string(),
                    a.height.to_string(),
                    a.frames.max(1).to_string(),
                    lp_threads.to_string(),
                ])
                .arg(&lp_prefix)
                .output()
                .map_err(|e| io(&lp_run, e))?;
            let stdout = String::from_utf8_lossy(&out.stdout);
            let last = stdout.lines().last().unwrap_or("").to_string();
            let ms = last
                .split("\"median_ms\":")
                .nth(1)
                .and_then(|r| r.split([',', '}']).next())
                .and_then(|v| v.trim().parse::<f64>().ok());
            Ok((ms, last))
        };
        let (mut lp_ms, mut lp_last) = (None::<f64>, String::new());
        for _ in 0..a.rounds.max(1) {
            if use_lp {
                let (ms, last) = run_lp()?;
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
                p.ms = p.ms.min(median(t));
            }
        }
        for p in &points {
            eprintln!("  {}: {:.3} ms, {}", p.setting, p.ms, p.err.to_json());
        }
        let mut lp_point = None;
        if use_lp {
            let png = with_suffix(&lp_prefix, ".png");
            let depth = with_suffix(&lp_prefix, ".depth.f32");
            if let (Some(ms), Ok(mut fb)) = (lp_ms, Framebuffer::load(&png, Some(&depth))) {
                // Coverage from depth (1.0 is the clear), as alpha like tegula's.
                if let Some(d) = fb.depth.clone() {
                    for (c, d) in fb.color.iter_mut().zip(d) {
                        c[3] = if d < 1.0 { 255 } else { 0 };
                    }
                }
                let err = tegula::compare::reference_error(
                    &fb,
                    tegula::DepthFormat::D32f,
                    &camera,
                    &reference,
                    &view,
                )?;
                eprintln!("  llvmpipe: {ms:.3} ms, {}", err.to_json());
                lp_point = Some(KnobPoint {
                    setting: "llvmpipe".into(),
                    ms,
                    err,
                });
            } else {
                eprintln!("  llvmpipe: no result ({lp_last})");
            }
        }
        type Metric = fn(&tegula::compare::ReferenceError) -> f64;
        let metrics: [(&str, &str, Metric, bool); 2] = [
            ("colour", "colour RMSE (8-bit levels)", |e| e.rmse, false),
            (
                "depth",
                "mean view-depth error (scene units)",
                |e| e.depth_error,
                true,
            ),
        ];
        let mut fronts = vec![];
        for (key, label, metric, log_y) in metrics {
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
            if let Some(p) = &lp_point {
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
            let png = c.write(&svg).map_err(|e| io(&svg, e))?;
            eprintln!(
                "tegula chart: wrote {} and {}",
                svg.display(),
                png.display()
            );
            fronts.push(pareto);
        }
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
    std::fs::write(&md, &table).map_err(|e| io(&md, e))?;
    let jl = a.out.join("knobs.jsonl");
    std::fs::write(&jl, &json).map_err(|e| io(&jl, e))?;
    print!("{table}");
    Ok(())
}
