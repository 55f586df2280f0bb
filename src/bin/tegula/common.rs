//! What the commands share: the render options (`Common`), their parsers, the renderer
//! options they make, the drawer (rasterizer or ray caster), scene loading and framing, and
//! small helpers (median, file suffixes, progress lines).

use std::io::IsTerminal as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::Args;
use tegula::glam::Vec3;
use tegula::{
    Bvh, Camera, DepthFormat, Encoding, Filter, FrameStats, Framebuffer, LoadOptions,
    RenderOptions, Renderer, Scene, Shading, Simd,
};

// The render options every drawing command takes (flattened into its arguments).
#[derive(Args, Clone)]
pub(crate) struct Common {
    /// Image width in pixels.
    #[arg(long, short = 'W', default_value_t = 1920)]
    pub(crate) width: u32,
    /// Image height in pixels.
    #[arg(long, short = 'H', default_value_t = 1080)]
    pub(crate) height: u32,
    /// Eye position x,y,z (default: auto-framed).
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    pub(crate) eye: Option<Vec3>,
    /// Target point x,y,z (default: the scene's centre).
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    pub(crate) target: Option<Vec3>,
    /// Worker threads (0 = one per CPU).
    #[arg(long, default_value_t = 0)]
    pub(crate) threads: usize,
    /// Tile edge in pixels (multiple of 8, 8..=128), or `auto`: 32 for scenes with fewer
    /// than 4 triangles per 32-pixel tile, else 64. Never changes the image.
    #[arg(long, default_value = "auto", value_parser = parse_tile)]
    pub(crate) tile: TileArg,
    /// Drop back faces (clockwise on screen).
    #[arg(long)]
    pub(crate) cull_back_faces: bool,
    /// Rasterize, or cast one primary ray per pixel (the accuracy reference).
    #[arg(long, value_enum, default_value_t = Method::Raster)]
    pub(crate) method: Method,
    /// Deferred (g-buffer, then lights per pixel) or forward (lights per fragment) shading.
    #[arg(long, value_enum, default_value_t = ShadingArg::Deferred)]
    pub(crate) shading: ShadingArg,
    /// Add N coloured point lights scattered over the scene's bounds (fixed seed).
    #[arg(long, default_value_t = 0)]
    pub(crate) lights: usize,
    /// Radius of the scattered lights, as a fraction of the scene's radius.
    #[arg(long, default_value_t = 0.2)]
    pub(crate) light_radius: f32,
    /// Fractional bits of snapped vertex coordinates (4 to 8).
    #[arg(long, default_value_t = tegula::limits::SUBPIXEL_BITS,
          value_parser = clap::value_parser!(u32).range(4..=8))]
    pub(crate) subpixel_bits: u32,
    /// Depth format: d16, d24 (unorm), d32f (float) or d32f-rev (float reversed-Z).
    #[arg(long, default_value = "d32f", value_parser = parse_depth)]
    pub(crate) depth: DepthFormat,
    /// Samples per pixel: 1, or 4 (rotated-grid MSAA, lit per sample).
    #[arg(long, default_value_t = 1, value_parser = parse_samples)]
    pub(crate) samples: u32,
    /// Texture filtering of diffuse maps: nearest, bilinear or mip.
    #[arg(long, default_value = "bilinear", value_parser = parse_filter)]
    pub(crate) filter: Filter,
    /// Every g-buffer channel whatever the scene needs (to measure the scene-driven layout).
    #[arg(long)]
    pub(crate) full_gbuffer: bool,
    /// Kernels: auto (the widest the CPU has, chosen at run time: AVX-512, else AVX2), avx2 (at
    /// most AVX2: for valgrind, which does not know AVX-512) or baseline (the build's
    /// compile-time SIMD, to measure dispatch). Same image either way.
    #[arg(long, default_value = "auto", value_parser = parse_simd)]
    pub(crate) simd: Simd,
}

/// `--shading`.
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum ShadingArg {
    Deferred,
    Forward,
}

/// `--method`.
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum Method {
    Raster,
    Raytrace,
}

/// One way to draw frames: the rasterizer, or the ray caster with its BVH built once.
pub(crate) struct Drawer {
    /// The renderer (its options, its threads).
    pub(crate) r: Renderer,
    /// The ray caster's BVH, with `--method raytrace`.
    pub(crate) bvh: Option<Bvh>,
}

impl Drawer {
    /// The renderer of `c` (and the BVH of `scene` with `--method raytrace`).
    pub(crate) fn new(c: &Common, encoding: Encoding, scene: &Scene) -> tegula::Result<Drawer> {
        let r = Renderer::new(options(c, encoding))?;
        let bvh = (c.method == Method::Raytrace).then(|| {
            let t = Instant::now();
            let b = Bvh::build(scene);
            eprintln!(
                "tegula: BVH over {} triangles built in {:.1} ms",
                scene.triangle_count(),
                t.elapsed().as_secs_f64() * 1e3
            );
            b
        });
        Ok(Drawer { r, bvh })
    }
    /// One frame of `s`.
    pub(crate) fn draw(
        &mut self,
        s: &Scene,
        cam: &Camera,
        fb: &mut Framebuffer,
    ) -> tegula::Result<FrameStats> {
        match &self.bvh {
            Some(b) => self.r.raytrace(s, b, cam, fb),
            None => self.r.render(s, cam, fb),
        }
    }
}

/// `--tile`: a size, or `auto` (`None`). A newtype, since clap reads an `Option` field as an
/// optional argument of the inner type.
#[derive(Clone, Copy, Debug)]
pub(crate) struct TileArg(Option<u32>);

fn parse_tile(s: &str) -> Result<TileArg, String> {
    if s == "auto" {
        return Ok(TileArg(None));
    }
    s.parse()
        .map(|t| TileArg(Some(t)))
        .map_err(|_| format!("tile size `{s}`: use a number of pixels or `auto`"))
}

fn parse_depth(s: &str) -> Result<DepthFormat, String> {
    DepthFormat::parse(s)
        .ok_or_else(|| format!("depth format `{s}`: use d16, d24, d32f or d32f-rev"))
}

fn parse_simd(s: &str) -> Result<Simd, String> {
    Simd::parse(s).ok_or_else(|| format!("simd `{s}`: use auto, avx2 or baseline"))
}

fn parse_filter(s: &str) -> Result<Filter, String> {
    Filter::parse(s).ok_or_else(|| format!("filter `{s}`: use nearest, bilinear or mip"))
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

/// The renderer options of `c`, with `encoding`.
pub(crate) fn options(c: &Common, encoding: Encoding) -> RenderOptions {
    RenderOptions {
        threads: c.threads,
        tile_size: c.tile.0,
        cull_back_faces: c.cull_back_faces,
        encoding,
        shading: match c.shading {
            ShadingArg::Deferred => Shading::Deferred,
            ShadingArg::Forward => Shading::Forward,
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
pub(crate) fn add_lights(scene: &mut Scene, c: &Common) -> tegula::Result<()> {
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

/// Loads an OBJ, printing its warnings on stderr.
pub(crate) fn load(path: &Path, opts: &LoadOptions) -> tegula::Result<Scene> {
    let loaded = tegula::load_obj(path, opts)?;
    for w in &loaded.warnings {
        eprintln!("tegula: warning: {w}");
    }
    Ok(loaded.scene)
}

/// The camera framing `scene`, or at `--eye` / `--target`.
pub(crate) fn framed(scene: &Scene, c: &Common) -> tegula::Result<Camera> {
    let bounds = scene.bounds.ok_or_else(|| {
        tegula::Error::InvalidParameter("the scene has no finite vertex to frame".into())
    })?;
    Camera::frame(&bounds, c.eye, c.target)
}

/// `p` with `suffix` appended to its last component (`a/b` + `.png` = `a/b.png`).
pub(crate) fn with_suffix(p: &Path, suffix: &str) -> PathBuf {
    let mut s = p.as_os_str().to_os_string();
    s.push(suffix);
    PathBuf::from(s)
}

/// The median of `v` (NaN when empty).
pub(crate) fn median(mut v: Vec<f64>) -> f64 {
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

/// Progress lines on stderr, `LABEL: STEP/TOTAL WHAT`, one per step, only when stderr is a
/// terminal (a log or a pipe gets the results alone).
pub(crate) struct Progress {
    label: &'static str,
    step: usize,
    total: usize,
    on: bool,
}

impl Progress {
    /// `total` steps under `label`, shown when stderr is a terminal.
    pub(crate) fn new(label: &'static str, total: usize) -> Progress {
        Progress {
            label,
            step: 0,
            total,
            on: std::io::stderr().is_terminal(),
        }
    }

    /// Counts one step and, when shown, prints its line (`what` is only called then).
    pub(crate) fn step(&mut self, what: impl FnOnce() -> String) {
        self.step += 1;
        if self.on {
            eprintln!("{}: {}/{} {}", self.label, self.step, self.total, what());
        }
    }
}
