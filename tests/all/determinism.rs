//! The output never depends on the thread count or the tile size: same input, same bytes.

use crate::support::*;

fn check(scene: &tegula::Scene, cam: &tegula::Camera, w: u32, h: u32) {
    let base = render(scene, cam, w, h, 1, 64);
    for (threads, tile) in [
        (2, 64),
        (1, 16),
        (2, 32),
        (2, 128),
        (3, 24),
        (5, 32),
        (8, 16),
    ] {
        let fb = render(scene, cam, w, h, threads, tile);
        assert!(
            fb.color == base.color,
            "colour differs at threads={threads} tile={tile}"
        );
        assert!(
            fb.depth == base.depth,
            "depth differs at threads={threads} tile={tile}"
        );
    }
}

#[test]
fn shared_models_are_byte_identical_across_threads_and_tiles() {
    for rel in ["spot/cow.obj", "teapot/teapot.obj", "spider/spider.obj"] {
        let p = find_model(rel).expect("committed model");
        let s = load_spec(&p);
        check(&s, &spec_camera(&s), 331, 197);
    }
}

#[test]
fn textured_scene_with_point_lights_is_byte_identical() {
    let (scene, cam) = tegula::demo::demo_scene();
    check(&scene, &cam, 400, 225);
    let p = find_model("spider/spider.obj").unwrap();
    let s = tegula::load_obj(&p, &tegula::LoadOptions::default())
        .unwrap()
        .scene;
    check(&s, &spec_camera(&s), 256, 256);
}

#[test]
fn the_automatic_tile_size_picks_by_density_and_draws_the_same_bytes() {
    use tegula::{Encoding, Framebuffer, RenderOptions, Renderer};
    // 331 x 197 has 11 x 7 = 77 tiles of 32 pixels: the teapot (6,320 triangles) is dense, a
    // 12-triangle cube sparse.
    let (w, h) = (331, 197);
    let mut picked = Vec::new();
    for rel in ["teapot/teapot.obj", "cube/cube.obj"] {
        let s = load_spec(&find_model(rel).expect("committed model"));
        let cam = spec_camera(&s);
        let mut r = Renderer::new(RenderOptions {
            threads: 2,
            encoding: Encoding::Linear,
            ..RenderOptions::default()
        })
        .unwrap();
        let mut fb = Framebuffer::new(w, h, true).unwrap();
        let stats = r.render(&s, &cam, &mut fb).unwrap();
        assert_eq!(
            stats.tile_size,
            tegula::auto_tile_size(s.triangles.len(), w, h)
        );
        picked.push(stats.tile_size);
        for tile in [32, 64] {
            let fixed = render(&s, &cam, w, h, 1, tile);
            assert!(
                fb.color == fixed.color && fb.depth == fixed.depth,
                "{rel}: auto vs {tile}"
            );
        }
    }
    assert_eq!(picked, [64, 32], "dense then sparse");
}

#[test]
fn a_mesh_of_many_vertex_batches_and_chunks_is_byte_identical() {
    // A wavy 160 x 160 grid: 25,921 vertices (7 vertex batches of 4,096) and 51,200
    // triangles, so every stage splits its work between the threads.
    let n = 160;
    let mut pos = Vec::new();
    for j in 0..=n {
        for i in 0..=n {
            let (x, y) = (i as f32 / n as f32 - 0.5, j as f32 / n as f32 - 0.5);
            pos.push(glam::Vec3::new(
                x,
                y,
                0.05 * (12.0 * x).sin() * (9.0 * y).cos(),
            ));
        }
    }
    let at = |i: u32, j: u32| j * (n + 1) + i;
    let mut tris = Vec::new();
    for j in 0..n {
        for i in 0..n {
            tris.push([at(i, j), at(i + 1, j), at(i + 1, j + 1)]);
            tris.push([at(i, j), at(i + 1, j + 1), at(i, j + 1)]);
        }
    }
    let s = tegula::Scene::from_triangles(pos, tris).unwrap();
    check(&s, &spec_camera(&s), 331, 197);
}

#[test]
fn frames_do_not_depend_on_the_calling_thread() {
    use rayon::prelude::*;
    use tegula::{Encoding, Framebuffer, RenderOptions, Renderer};
    // The calling thread works on its frames (see `pipeline::Team`): a renderer used from
    // another thread than the one that made it, and renderers called from inside another
    // rayon pool's workers, several at once, draw the same bytes.
    let s = load_spec(&find_model("spider/spider.obj").expect("committed model"));
    let cam = spec_camera(&s);
    let (w, h) = (257, 171);
    let base = render(&s, &cam, w, h, 1, 32);
    let opts = RenderOptions {
        threads: 2,
        tile_size: Some(32),
        encoding: Encoding::Linear,
        ..RenderOptions::default()
    };
    let mut r = Renderer::new(opts.clone()).unwrap();
    let moved = std::thread::scope(|t| {
        t.spawn(|| {
            let mut fb = Framebuffer::new(w, h, true).unwrap();
            for _ in 0..3 {
                r.render(&s, &cam, &mut fb).unwrap();
            }
            fb
        })
        .join()
        .unwrap()
    });
    assert!(
        moved.color == base.color && moved.depth == base.depth,
        "another thread"
    );
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(3)
        .build()
        .unwrap();
    let frames: Vec<Framebuffer> = pool.install(|| {
        (0..6)
            .into_par_iter()
            .map(|_| render_with(&s, &cam, w, h, opts.clone()))
            .collect()
    });
    for fb in frames {
        assert!(
            fb.color == base.color && fb.depth == base.depth,
            "inside a pool"
        );
    }
}

#[test]
fn a_renderer_draws_each_frame_as_a_fresh_one_would() {
    use tegula::{Encoding, Framebuffer, RenderOptions, Renderer};
    // The tile workers keep buffers and per-triangle caches from frame to frame, keyed by ids
    // that mean the same triangles in the next frame; a new camera moves every triangle's
    // planes. Smooth normals and one light (the fused pass), then textures (the g-buffer).
    let p = find_model("spider/spider.obj").expect("committed model");
    let textured = tegula::load_obj(&p, &tegula::LoadOptions::default())
        .unwrap()
        .scene;
    for (rel, s) in [("spec", load_spec(&p)), ("textured", textured)] {
        let a = spec_camera(&s);
        let mut b = a;
        b.eye = a.target + glam::Quat::from_rotation_y(0.7) * (a.eye - a.target);
        let (w, h) = (240, 150);
        let fresh = render(&s, &b, w, h, 1, 32);
        let mut r = Renderer::new(RenderOptions {
            threads: 1,
            tile_size: Some(32),
            encoding: Encoding::Linear,
            ..RenderOptions::default()
        })
        .unwrap();
        let mut fb = Framebuffer::new(w, h, true).unwrap();
        r.render(&s, &a, &mut fb).unwrap();
        let first = fb.color.clone();
        r.render(&s, &b, &mut fb).unwrap();
        assert!(
            first != fb.color,
            "{rel}: the cameras see different pictures"
        );
        assert!(
            fb.color == fresh.color && fb.depth == fresh.depth,
            "{rel}: {} pixels differ from a fresh renderer's",
            differing_pixels(&fb, &fresh)
        );
    }
}
