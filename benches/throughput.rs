//! Throughput benchmarks (criterion): triangle and fill rate by triangle size, time per pipeline
//! stage, thread scaling, tile sizes and point-light counts, and the memory bandwidth that
//! bounds the scaling of large frames.
//!
//! `cargo bench --bench throughput -- --quick`; select with a filter, e.g. `-- fillrate`.
//! Models come from `../shared/models` (or `$TEGULA_MODELS`) when present, else from the
//! committed test models.

use std::path::PathBuf;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use tegula::glam::Vec3;
use tegula::{Camera, Framebuffer, Lights, RenderOptions, Renderer, Scene, SceneBuilder};

fn model(rel: &str) -> Option<Scene> {
    let shared = std::env::var("TEGULA_MODELS")
        .map(PathBuf::from)
        .unwrap_or_else(|_| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/models"));
    let committed = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/models");
    [shared.join(rel), committed.join(rel)]
        .into_iter()
        .find(|p| p.is_file())
        .map(|p| {
            tegula::load_obj(p, &tegula::LoadOptions::scene_spec())
                .unwrap()
                .scene
        })
}

fn sphere(tris: u32) -> Scene {
    let mut b = SceneBuilder::new();
    let stacks = ((tris as f32 / 4.0).sqrt() as u32).max(4);
    tegula::demo::add_sphere(&mut b, Vec3::ZERO, 1.0, tris / (2 * stacks), stacks, 0);
    b.build(Lights::scene_spec()).unwrap()
}

fn spec_camera(s: &Scene) -> Camera {
    Camera::frame(&s.bounds.unwrap(), None, None).unwrap()
}

fn renderer(threads: usize, tile: u32) -> Renderer {
    Renderer::new(RenderOptions {
        threads,
        tile_size: Some(tile),
        ..RenderOptions::default()
    })
    .unwrap()
}

/// MaskedOcclusionCulling's FillrateTest, adapted: `n` right triangles with legs of `leg`
/// pixels at random places of a 1920×1080 target, at random depths (a camera that maps the
/// plane z = 0 to pixels 1:1, triangles pushed along their view rays).
fn fillrate_scene(leg: f32, n: usize) -> (Scene, Camera) {
    let (w, h) = (1920.0f32, 1080.0f32);
    let cam = Camera {
        eye: Vec3::new(0.0, 0.0, 1.0),
        target: Vec3::ZERO,
        up: Vec3::Y,
        fov_y_deg: (2.0 * (h / 2.0 / 1024.0).atan()).to_degrees(),
        near: 0.01,
        far: 100.0,
    };
    let mut b = SceneBuilder::new();
    let mut s = tegula::demo::Lcg::new(0x1234_5678u64);
    let mut rnd = || s.next_f32();
    for _ in 0..n {
        let (x, y) = (rnd() * (w - leg), rnd() * (h - leg));
        let depth = 0.5 + rnd() * 10.0;
        let p = |px: f32, py: f32| {
            let on_plane = Vec3::new((px - w / 2.0) / 1024.0, (h / 2.0 - py) / 1024.0, 0.0);
            cam.eye + (on_plane - cam.eye) * depth
        };
        let v = [p(x, y), p(x + leg, y), p(x, y + leg)].map(|q| b.vertex(q, None, None));
        b.triangle(v, 0);
    }
    (b.build(Lights::scene_spec()).unwrap(), cam)
}

fn fillrate(c: &mut Criterion) {
    let mut g = c.benchmark_group("fillrate");
    g.sample_size(10).measurement_time(Duration::from_secs(3));
    let mut fb = Framebuffer::new(1920, 1080, false).unwrap();
    let mut r = renderer(0, 64);
    for leg in [1.0f32, 4.0, 16.0, 64.0, 256.0] {
        // About 64 Mpx of triangle area, at most 1M triangles.
        let n = ((64e6 / (leg * leg / 2.0)) as usize).clamp(1000, 1_000_000);
        let (s, cam) = fillrate_scene(leg, n);
        // Elements = triangles: Melem/s is Mtris/s; Gpix/s = Mtris/s · leg² / 2 / 1000.
        g.throughput(Throughput::Elements(n as u64));
        g.bench_with_input(BenchmarkId::new("leg_px", leg as u32), &leg, |b, _| {
            b.iter(|| r.render(&s, &cam, &mut fb).unwrap())
        });
    }
    g.finish();
}

/// Time per stage, from the renderer's own stage clocks (`FrameStats`).
fn stages(c: &mut Criterion) {
    let mut g = c.benchmark_group("stage");
    g.sample_size(10).measurement_time(Duration::from_secs(2));
    let mut scenes: Vec<(String, Scene)> = vec![("sphere_1m".into(), sphere(1_000_000))];
    for (name, rel) in [
        ("bunny", "stanford_bunny/stanford-bunny.obj"),
        ("spot", "spot/cow.obj"),
    ] {
        if let Some(s) = model(rel) {
            scenes.push((name.into(), s));
        }
    }
    let mut fb = Framebuffer::new(1920, 1080, false).unwrap();
    let mut r = renderer(0, 64);
    for (name, s) in &scenes {
        let cam = spec_camera(s);
        type Pick = fn(&tegula::FrameStats) -> Duration;
        let picks: [(&str, Pick); 3] = [
            ("vertex", |f| f.vertex_time),
            ("clip_setup_bin", |f| f.front_time),
            ("raster_shade_resolve", |f| f.tile_time),
        ];
        for (stage, pick) in picks {
            g.bench_function(BenchmarkId::new(stage, name), |b| {
                b.iter_custom(|iters| {
                    (0..iters)
                        .map(|_| pick(&r.render(s, &cam, &mut fb).unwrap()))
                        .sum()
                })
            });
        }
    }
    g.finish();
}

fn scaling(c: &mut Criterion) {
    let mut g = c.benchmark_group("scaling");
    g.sample_size(10).measurement_time(Duration::from_secs(3));
    let s = model("stanford_bunny/stanford-bunny.obj").unwrap_or_else(|| sphere(100_000));
    let big = sphere(1_000_000);
    let mut fb = Framebuffer::new(1920, 1080, false).unwrap();
    for (name, scene) in [("bunny", &s), ("sphere_1m", &big)] {
        let cam = spec_camera(scene);
        for threads in [1, 2] {
            let mut r = renderer(threads, 64);
            g.bench_function(BenchmarkId::new(format!("{name}_threads"), threads), |b| {
                b.iter(|| r.render(scene, &cam, &mut fb).unwrap())
            });
        }
        for tile in [16, 32, 64, 128] {
            let mut r = renderer(0, tile);
            g.bench_function(BenchmarkId::new(format!("{name}_tile"), tile), |b| {
                b.iter(|| r.render(scene, &cam, &mut fb).unwrap())
            });
        }
    }
    g.finish();
}

fn lights(c: &mut Criterion) {
    let mut g = c.benchmark_group("lights");
    g.sample_size(10).measurement_time(Duration::from_secs(2));
    let base = model("spot/cow.obj").unwrap_or_else(|| sphere(10_000));
    let cam = spec_camera(&base);
    let b = base.bounds.unwrap();
    let mut fb = Framebuffer::new(1920, 1080, false).unwrap();
    let mut r = renderer(0, 64);
    for n in [1usize, 16, 256, 4096] {
        let mut s = base.clone();
        s.lights.points = tegula::demo::scatter_lights(&b, n, b.radius() * 0.2, 1);
        g.bench_with_input(BenchmarkId::new("point_lights", n), &n, |bch, _| {
            bch.iter(|| r.render(&s, &cam, &mut fb).unwrap())
        });
    }
    g.finish();
}

/// Memory bandwidth at 1 and 2 threads: a triad over 64 MiB buffers per thread, far beyond
/// the caches. A large frame's stages wait on memory in part, and that part can scale with
/// threads no better than this does; read `scaling` against it.
fn memory(c: &mut Criterion) {
    let mut g = c.benchmark_group("memory");
    g.sample_size(10).measurement_time(Duration::from_secs(3));
    const N: usize = 16 << 20;
    let mut bufs: Vec<(Vec<f32>, Vec<f32>)> =
        (0..2).map(|_| (vec![1.0; N], vec![1.0; N])).collect();
    for threads in [1usize, 2] {
        // Per element: x read, y read and written.
        g.throughput(Throughput::Bytes((threads * N * 4 * 3) as u64));
        g.bench_function(BenchmarkId::new("triad_threads", threads), |b| {
            b.iter(|| {
                std::thread::scope(|sc| {
                    for (x, y) in bufs.iter_mut().take(threads) {
                        sc.spawn(move || {
                            for (y, x) in y.iter_mut().zip(x.iter()) {
                                *y = 0.5 * *x + 0.5 * *y;
                            }
                        });
                    }
                })
            })
        });
    }
    g.finish();
}

criterion_group!(benches, fillrate, stages, scaling, lights, memory);
criterion_main!(benches);
