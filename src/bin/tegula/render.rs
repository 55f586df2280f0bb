//! `tegula render`: one frame of a model, or of the built-in demo scene, to a PNG.

use std::path::PathBuf;
use std::time::Instant;

use clap::Args;
use tegula::{Encoding, Framebuffer, LoadOptions};

use crate::common::{add_lights, framed, load, Common, Drawer};

#[derive(Args)]
pub(crate) struct RenderArgs {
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

/// Runs the command.
pub(crate) fn render(a: RenderArgs) -> tegula::Result<()> {
    tegula::validate_size(a.common.width, a.common.height)?;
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
