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
    let o = RenderOptions {
        threads,
        tile_size: Some(tile),
        encoding: Encoding::Linear,
        ..RenderOptions::default()
    };
    render_with(s, cam, w, h, o)
}

/// How many pixels two frames' colours differ in.
pub fn differing_pixels(a: &Framebuffer, b: &Framebuffer) -> usize {
    a.color.iter().zip(&b.color).filter(|(x, y)| x != y).count()
}

/// Renders a `w × h` frame with depth under options `o`.
pub fn render_with(s: &Scene, cam: &Camera, w: u32, h: u32, o: RenderOptions) -> Framebuffer {
    let mut r = Renderer::new(o).expect("renderer");
    let mut fb = Framebuffer::new(w, h, true).expect("framebuffer");
    r.render(s, cam, &mut fb).expect("render");
    fb
}

/// Reads an RGB(A) PNG into RGBA pixels.
pub fn read_png(path: &std::path::Path) -> (u32, u32, Vec<[u8; 4]>) {
    let fb = Framebuffer::load(path, None).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    (fb.width, fb.height, fb.color)
}

/// Two unlit materials, red and green (emissive only): which surface a pixel shows is its
/// colour. Returns `(red, green)`.
pub fn red_and_green(b: &mut tegula::SceneBuilder) -> (u32, u32) {
    let mut m = |name: &str, c: glam::Vec3| {
        b.material(tegula::Material {
            emissive: c,
            ..tegula::Material::diffuse(name, glam::Vec3::ZERO)
        })
    };
    (m("red", glam::Vec3::X), m("green", glam::Vec3::Y))
}

/// A 64² checkerboard (texels 230 and 20) on a 40-unit ground plane seen from 1 unit above it,
/// unlit (ambient 1): magnified at the bottom of the image, strongly minified towards the
/// horizon.
pub fn checker_ground() -> (Scene, Camera) {
    use glam::Vec3;
    let mut b = tegula::SceneBuilder::new();
    let tex = b.texture(tegula::demo::checker(64, 8, [230; 3], [20; 3]));
    let m = b.material(tegula::Material {
        diffuse: Vec3::ONE,
        diffuse_map: Some(tex),
        ..tegula::Material::default()
    });
    tegula::demo::add_ground(&mut b, Vec3::ZERO, 20.0, 4.0, m);
    let cam = Camera {
        eye: Vec3::new(0.0, 1.0, 19.0),
        target: Vec3::new(0.0, 0.6, 10.0),
        up: Vec3::Y,
        fov_y_deg: 60.0,
        near: 0.1,
        far: 100.0,
    };
    (b.build(unlit()).expect("scene"), cam)
}

/// Ambient light 1 only: every surface shows its albedo (and emission) unshaded.
pub fn unlit() -> tegula::Lights {
    tegula::Lights {
        ambient: glam::Vec3::ONE,
        directional: vec![],
        points: vec![],
    }
}

pub mod naive;
pub mod sweeps;
