//! End-to-end frame time on generated scenes (no files needed): the built-in demo scene, and a
//! SCENE_SPEC-lit UV sphere of 100k triangles at each tile size.
//!
//! `cargo bench --bench frame` (or `-- --quick`).

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use tegula::{Camera, Framebuffer, Lights, RenderOptions, Renderer, SceneBuilder};

fn sphere(tris_target: u32) -> tegula::Scene {
    let mut b = SceneBuilder::new();
    let stacks = ((tris_target as f32 / 4.0).sqrt() as u32).max(4);
    let slices = tris_target / (2 * stacks);
    tegula::demo::add_sphere(&mut b, tegula::glam::Vec3::ZERO, 1.0, slices, stacks, 0);
    b.build(Lights::scene_spec()).unwrap()
}

fn frame(c: &mut Criterion) {
    let (demo, demo_cam) = tegula::demo::demo_scene();
    let mut g = c.benchmark_group("frame");
    g.sample_size(20);
    let mut fb = Framebuffer::new(1280, 720, false).unwrap();
    let mut r = Renderer::new(RenderOptions::default()).unwrap();
    g.bench_function("demo_1280x720", |b| {
        b.iter(|| r.render(&demo, &demo_cam, &mut fb).unwrap())
    });

    let s = sphere(100_000);
    let cam = Camera::frame(&s.bounds.unwrap(), None, None).unwrap();
    let mut fb = Framebuffer::new(1920, 1080, true).unwrap();
    for tile in [16, 32, 64, 128] {
        let mut r = Renderer::new(RenderOptions {
            tile_size: Some(tile),
            ..RenderOptions::default()
        })
        .unwrap();
        g.bench_with_input(
            BenchmarkId::new("sphere100k_1080p_tile", tile),
            &tile,
            |b, _| b.iter(|| r.render(&s, &cam, &mut fb).unwrap()),
        );
    }
    g.finish();
}

criterion_group!(benches, frame);
criterion_main!(benches);
