//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::PathBuf;
use tegula::{Camera, Encoding, Framebuffer, LoadOptions, RenderOptions, Renderer, Scene};

/// Where the shared models are: `$TEGULA_MODELS`, else `../shared/models` next to the checkout.
pub fn shared_models() -> Option<PathBuf> {
    if let Ok(p) = std::env::var("TEGULA_MODELS") {
        return Some(PathBuf::from(p));
    }
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/models");
    p.is_dir().then_some(p)
}

/// The models committed with the tests (a small, freely licensed subset of the shared ones).
pub fn committed_models() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/models")
}

/// Finds a model by its path relative to a models folder: committed copy first, then shared.
pub fn find_model(rel: &str) -> Option<PathBuf> {
    let c = committed_models().join(rel);
    if c.is_file() {
        return Some(c);
    }
    shared_models().map(|d| d.join(rel)).filter(|p| p.is_file())
}

/// Loads a model the way SCENE_SPEC.md prescribes.
pub fn load_spec(path: &std::path::Path) -> Scene {
    tegula::load_obj(path, &LoadOptions::scene_spec())
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .scene
}

/// The SCENE_SPEC camera for a scene.
pub fn spec_camera(s: &Scene) -> Camera {
    Camera::frame(&s.bounds.expect("bounds"), None, None).expect("camera")
}

/// Renders with the given threads and tile size (linear encoding, depth on).
pub fn render(s: &Scene, cam: &Camera, w: u32, h: u32, threads: usize, tile: u32) -> Framebuffer {
    let mut r = Renderer::new(RenderOptions {
        threads,
        tile_size: tile,
        encoding: Encoding::Linear,
        ..RenderOptions::default()
    })
    .expect("renderer");
    let mut fb = Framebuffer::new(w, h, true).expect("framebuffer");
    r.render(s, cam, &mut fb).expect("render");
    fb
}

/// Reads an RGB(A) PNG into RGBA pixels.
pub fn read_png(path: &std::path::Path) -> (u32, u32, Vec<[u8; 4]>) {
    let img = image::open(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .to_rgba8();
    let (w, h) = img.dimensions();
    (w, h, img.pixels().map(|p| p.0).collect())
}

pub mod naive;
pub mod sweeps;
