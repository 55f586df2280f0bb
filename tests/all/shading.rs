//! Shading at scale: forward == deferred, light culling is exact, transparency blends in order.

use crate::support::*;
use tegula::glam::Vec3;
use tegula::{Camera, Encoding, Material, RenderOptions, Scene, SceneBuilder, Shading};

fn opts(shading: Shading) -> RenderOptions {
    RenderOptions {
        threads: 2,
        shading,
        encoding: Encoding::Srgb,
        ..RenderOptions::default()
    }
}

/// Opaque test scenes: the demo (textures, specular, 4 point lights), models under the
/// SCENE_SPEC light alone, a model with 300 scattered lights, and one with 3000 small lights.
fn opaque_scenes() -> Vec<(String, Scene, Camera)> {
    let mut v = vec![];
    let (demo, cam) = tegula::demo::demo_scene();
    v.push(("demo".to_string(), demo, cam));
    // The SCENE_SPEC lighting only (the deferred path's 8-wide directional shader).
    let p = find_model("spider/spider.obj").unwrap();
    let s = load_spec(&p);
    let c = spec_camera(&s);
    v.push(("spider (spec)".to_string(), s, c));
    // Flat normals under the same lighting: the rasterizer writes each triangle's colour in
    // place of its id (one material, then several, with an emitter among them).
    for (rel, materials) in [
        ("teapot/teapot.obj", false),
        ("cornell_box/CornellBox-Original.obj", true),
    ] {
        let s = tegula::load_obj(find_model(rel).unwrap(), &tegula::LoadOptions { materials })
            .unwrap()
            .scene;
        assert!(s.lights.points.is_empty());
        let c = spec_camera(&s);
        v.push((format!("{rel} (flat, materials: {materials})"), s, c));
    }
    for (rel, n, frac) in [
        ("spot/cow.obj", 300, 0.3),
        ("teapot/teapot.obj", 3000, 0.08),
    ] {
        let p = find_model(rel).unwrap();
        let mut s = tegula::load_obj(&p, &tegula::LoadOptions::default())
            .unwrap()
            .scene;
        let b = s.bounds.unwrap();
        s.lights.points = tegula::demo::scatter_lights(&b, n, b.radius() * frac, 7);
        let cam = spec_camera(&s);
        v.push((format!("{rel} + {n} lights"), s, cam));
    }
    v
}

#[test]
fn forward_equals_deferred_on_opaque_scenes() {
    for (name, s, cam) in opaque_scenes() {
        // A width that is no multiple of 8: the right edge's 8-pixel groups are cut.
        let d = render_with(&s, &cam, 317, 203, opts(Shading::Deferred));
        let f = render_with(&s, &cam, 317, 203, opts(Shading::Forward));
        let differ = differing_pixels(&d, &f);
        assert_eq!(differ, 0, "{name}: {differ} pixels differ");
        assert!(d.depth == f.depth, "{name}: depth");
    }
}

/// Under the spec's linear encoding, the smooth models' tiles take the one-light shader
/// (one directional light, no texture, one material): it must give forward shading's bytes.
#[test]
fn forward_equals_deferred_under_the_one_light_shader() {
    // Models committed with the tests: a fresh checkout has no `../shared`.
    for rel in [
        "spider/spider.obj",
        "transparency_d_tr/tr-and-d-issue-43.obj",
    ] {
        let s = load_spec(&find_model(rel).unwrap());
        let cam = spec_camera(&s);
        let linear = |shading| RenderOptions {
            encoding: Encoding::Linear,
            ..opts(shading)
        };
        let d = render_with(&s, &cam, 317, 203, linear(Shading::Deferred));
        let f = render_with(&s, &cam, 317, 203, linear(Shading::Forward));
        assert!(d.color.iter().any(|p| p != &d.color[0]), "{rel}: drawn");
        assert_eq!(differing_pixels(&d, &f), 0, "{rel}");
        assert!(d.depth == f.depth, "{rel}: depth");
    }
}

/// A smooth scene with flat faces in it (a box's faces have three equal corner normals
/// each) under one directional light, grey and coloured: its tiles shade the normals as they
/// interpolate them, one colour per run of a flat face, and must give forward shading's bytes.
#[test]
fn forward_equals_deferred_on_the_flat_faces_of_a_smooth_scene() {
    let coloured = tegula::Lights {
        ambient: Vec3::new(0.1, 0.2, 0.05),
        directional: vec![tegula::DirectionalLight {
            direction: Vec3::new(0.3, 0.8, 0.52).normalize(),
            color: Vec3::new(1.2, 0.7, 0.95),
        }],
        points: vec![],
    };
    for (lights, diffuse) in [
        (tegula::Lights::scene_spec(), Vec3::splat(0.8)),
        (coloured, Vec3::new(0.9, 0.55, 0.3)),
    ] {
        let mut b = SceneBuilder::new();
        let m = b.material(Material::diffuse("one", diffuse));
        tegula::demo::add_box(
            &mut b,
            Vec3::new(-0.6, 0.0, 0.0),
            Vec3::new(0.5, 0.7, 0.4),
            m,
        );
        tegula::demo::add_sphere(&mut b, Vec3::new(0.7, 0.1, 0.2), 0.6, 24, 12, m);
        let s = b.build(lights).unwrap();
        assert!(matches!(s.normals, tegula::Normals::PerVertex(_)));
        let cam = Camera {
            eye: Vec3::new(1.5, 1.8, 4.0),
            ..cam()
        };
        let linear = |shading| RenderOptions {
            encoding: Encoding::Linear,
            ..opts(shading)
        };
        let d = render_with(&s, &cam, 317, 203, linear(Shading::Deferred));
        let f = render_with(&s, &cam, 317, 203, linear(Shading::Forward));
        // The box shows three faces of one colour each; the sphere many more colours.
        let mut colours: Vec<[u8; 4]> = d.color.clone();
        colours.sort_unstable();
        colours.dedup();
        assert!(colours.len() > 20, "{} colours", colours.len());
        assert_eq!(differing_pixels(&d, &f), 0, "{:?}", s.lights.ambient);
        assert!(d.depth == f.depth);
    }
}

#[test]
fn light_culling_never_drops_a_light_that_reaches_a_pixel() {
    for (name, s, cam) in opaque_scenes() {
        let reference = render_with(
            &s,
            &cam,
            320,
            200,
            RenderOptions {
                cull_lights: false,
                ..opts(Shading::Deferred)
            },
        );
        for (cluster, tile) in [(true, 64), (false, 64), (true, 16)] {
            let o = RenderOptions {
                cluster_lights: cluster,
                tile_size: Some(tile),
                ..opts(Shading::Deferred)
            };
            let culled = render_with(&s, &cam, 320, 200, o);
            let differ = differing_pixels(&reference, &culled);
            assert_eq!(differ, 0, "{name}, clustered {cluster}, tile {tile}: {differ} pixels differ from unculled shading");
        }
    }
}

fn cam() -> Camera {
    Camera {
        eye: Vec3::new(0.0, 0.0, 5.0),
        target: Vec3::ZERO,
        up: Vec3::Y,
        fov_y_deg: 40.0,
        near: 0.5,
        far: 20.0,
    }
}

fn quad(b: &mut SceneBuilder, half: f32, z: f32, m: u32) {
    let v: Vec<u32> = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
        .iter()
        .map(|&(x, y)| b.vertex(Vec3::new(x * half, y * half, z), Some(Vec3::Z), None))
        .collect();
    b.triangle([v[0], v[1], v[2]], m);
    b.triangle([v[0], v[2], v[3]], m);
}

#[test]
fn transparent_quads_blend_back_to_front_to_the_exact_colour() {
    let bg = [10u8, 20, 30, 255];
    let layers = [
        (Vec3::new(0.9, 0.1, 0.1), 0.5f32, -1.0f32),
        (Vec3::new(0.1, 0.8, 0.2), 0.25, 0.0),
        (Vec3::new(0.2, 0.3, 0.9), 0.75, 1.0),
    ];
    // Submission orders: front to back, back to front, shuffled: the result is the same.
    for order in [[0usize, 1, 2], [2, 1, 0], [1, 2, 0]] {
        let mut b = SceneBuilder::new();
        let opaque = b.material(Material::diffuse("opaque", Vec3::new(0.5, 0.5, 0.5)));
        quad(&mut b, 0.3, -2.0, opaque); // an opaque quad behind the middle
        for &k in &order {
            let (c, a, z) = layers[k];
            let m = b.material(Material {
                opacity: a,
                ..Material::diffuse("glass", c)
            });
            quad(&mut b, 1.0, z, m);
        }
        let s = b.build(unlit()).unwrap();
        let o = RenderOptions {
            background: bg,
            encoding: Encoding::Linear,
            ..opts(Shading::Deferred)
        };
        let fb = render_with(&s, &cam(), 101, 101, o);
        // Expected: background (or the opaque quad), then far to near.
        let blend = |under: [f32; 3]| {
            let mut d = under;
            for &(c, a, _) in &layers {
                for ch in 0..3 {
                    d[ch] = a * c[ch] + (1.0 - a) * d[ch];
                }
            }
            d.map(|v| (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8)
        };
        let want_edge = blend(bg.map(|x| x as f32 / 255.0)[..3].try_into().unwrap());
        let want_mid = blend([0.5; 3]);
        let px = fb.pixel(38, 50);
        assert_eq!(&px[..3], &want_edge, "order {order:?}: over the background");
        let pm = fb.pixel(50, 50);
        assert_eq!(&pm[..3], &want_mid, "order {order:?}: over the opaque quad");
        // The opaque depth stays: transparent surfaces do not write depth.
        let d = fb.depth.as_ref().unwrap();
        assert_eq!(d[50 * 101 + 38], 1.0);
        // Transparent quads in front of the opaque one leave its depth.
        assert!(d[50 * 101 + 50] < 1.0);
    }
}

#[test]
fn no_double_blending_on_shared_edges() {
    // A jittered grid of triangles at alpha 0.5 covering the whole view: every pixel the same.
    let mut b = SceneBuilder::new();
    let m = b.material(Material {
        opacity: 0.5,
        ..Material::diffuse("half", Vec3::new(0.8, 0.6, 0.4))
    });
    let n = 17;
    let mut ids = vec![];
    for j in 0..=n {
        for i in 0..=n {
            let interior = i % n != 0 && j % n != 0;
            let jit = if interior {
                ((i * 31 + j * 17) % 11) as f32 / 11.0 - 0.5
            } else {
                0.0
            };
            let jit2 = if interior {
                ((i * 7 + j * 29) % 13) as f32 / 13.0 - 0.5
            } else {
                0.0
            };
            let p = Vec3::new(
                (i as f32 + jit * 0.8) / n as f32 * 8.0 - 4.0,
                (j as f32 + jit2 * 0.8) / n as f32 * 8.0 - 4.0,
                0.0,
            );
            ids.push(b.vertex(p, Some(Vec3::Z), None));
        }
    }
    for j in 0..n {
        for i in 0..n {
            let a = ids[j * (n + 1) + i];
            let bb = ids[j * (n + 1) + i + 1];
            let c = ids[(j + 1) * (n + 1) + i + 1];
            let d = ids[(j + 1) * (n + 1) + i];
            b.triangle([a, bb, c], m);
            b.triangle([a, c, d], m);
        }
    }
    let s = b.build(unlit()).unwrap();
    for tile in [16, 64] {
        let fb = render_with(
            &s,
            &cam(),
            160,
            120,
            RenderOptions {
                tile_size: Some(tile),
                ..opts(Shading::Deferred)
            },
        );
        let first = fb.color[0];
        let odd = fb.color.iter().filter(|&&p| p != first).count();
        assert_eq!(odd, 0, "tile {tile}: {odd} pixels differ from {first:?}");
        assert_ne!(first, [0, 0, 0, 255]);
    }
}

#[test]
fn transparency_is_deterministic_across_threads_and_tiles() {
    let mut scenes: Vec<(Scene, Camera)> = vec![];
    if let Some(p) = find_model("living_room/living_room.obj") {
        let s = tegula::load_obj(&p, &tegula::LoadOptions::default())
            .unwrap()
            .scene;
        let c = Camera {
            eye: Vec3::new(5.1052, 0.7311, -2.3179),
            target: Vec3::new(4.1434, 0.8055, -2.0544),
            fov_y_deg: 60.0,
            ..spec_camera(&s)
        };
        scenes.push((s, c));
    }
    // Always: the transparency test model (d 0.75) plus a few intersecting transparent quads.
    let p = find_model("transparency_d_tr/tr-and-d-issue-43.obj").unwrap();
    let s = tegula::load_obj(&p, &tegula::LoadOptions::default())
        .unwrap()
        .scene;
    assert!(s.materials.iter().any(|m| m.opacity < 1.0));
    let c = spec_camera(&s);
    scenes.push((s, c));
    for (s, c) in &scenes {
        let base = render_with(
            s,
            c,
            200,
            150,
            RenderOptions {
                threads: 1,
                ..opts(Shading::Deferred)
            },
        );
        for (threads, tile, shading) in [
            (2, 64, Shading::Deferred),
            (2, 16, Shading::Forward),
            (3, 40, Shading::Deferred),
        ] {
            let fb = render_with(
                s,
                c,
                200,
                150,
                RenderOptions {
                    threads,
                    tile_size: Some(tile),
                    ..opts(shading)
                },
            );
            assert!(
                fb.color == base.color,
                "threads {threads} tile {tile} {shading:?}"
            );
        }
    }
}

/// Flat tiles get their colours from the front end only where the scene has no point light.
/// Here its one point light sits behind the camera and reaches nothing on screen, so light
/// culling drops it: the tiles still take the flat path, computing the colours themselves. The
/// image must be the one without the light (front-end colours) and forward shading's.
#[test]
fn flat_tiles_shade_alike_with_and_without_the_front_ends_colours() {
    let s = tegula::load_obj(
        find_model("teapot/teapot.obj").unwrap(),
        &tegula::LoadOptions { materials: false },
    )
    .unwrap()
    .scene;
    let cam = spec_camera(&s);
    let mut lit = s.clone();
    let back = cam.eye + (cam.eye - cam.target).normalize() * 10.0 * cam.near;
    lit.lights.points.push(tegula::PointLight {
        position: back,
        color: Vec3::ONE,
        intensity: 1.0,
        radius: cam.near,
    });
    let (w, h) = (317, 203);
    let mut r = tegula::Renderer::new(opts(Shading::Deferred)).unwrap();
    let mut culled = tegula::Framebuffer::new(w, h, true).unwrap();
    let stats = r.render(&lit, &cam, &mut culled).unwrap();
    assert_eq!(stats.light_tile_pairs, 0, "the light reaches no tile");
    let plain = render_with(&s, &cam, w, h, opts(Shading::Deferred));
    let forward = render_with(&lit, &cam, w, h, opts(Shading::Forward));
    assert!(
        plain.color.iter().any(|p| p != &plain.color[0]),
        "something drawn"
    );
    assert_eq!(differing_pixels(&culled, &plain), 0);
    assert_eq!(differing_pixels(&culled, &forward), 0);
    assert!(culled.depth == plain.depth);
}

#[test]
fn equal_vertex_normals_render_as_one_normal_per_triangle_does() {
    // transparency_d_tr's every face has one normal at its three corners: the scene keeps one
    // per triangle, and renders on the flat paths. In its per-vertex form each triangle's
    // three corners are still equal, so it is not interpolated either: the same bytes, under
    // both encodings (linear takes the one-light shader).
    let flat = load_spec(&find_model("transparency_d_tr/tr-and-d-issue-43.obj").unwrap());
    let tegula::Normals::PerTriangle(nf) = &flat.normals else {
        panic!("expected one normal per triangle")
    };
    let mut nv = vec![Vec3::ZERO; flat.positions.len()];
    for (t, &n) in flat.triangles.iter().zip(nf) {
        for &v in t {
            nv[v as usize] = n;
        }
    }
    for (t, &n) in flat.triangles.iter().zip(nf) {
        assert!(
            t.iter().all(|&v| nv[v as usize] == n),
            "a vertex of two normals"
        );
    }
    let mut smooth = flat.clone();
    smooth.normals = tegula::Normals::PerVertex(nv);
    let cam = spec_camera(&flat);
    let (w, h) = (640, 360);
    for shading in [Shading::Deferred, Shading::Forward] {
        for encoding in [Encoding::Srgb, Encoding::Linear] {
            let o = RenderOptions {
                encoding,
                ..opts(shading)
            };
            let a = render_with(&flat, &cam, w, h, o.clone());
            let b = render_with(&smooth, &cam, w, h, o);
            let drawn = a.color.iter().filter(|p| **p != a.color[0]).count();
            assert!(drawn > 10_000, "{shading:?}: {drawn} pixels drawn");
            assert!(a.depth == b.depth, "{shading:?}: depth differs");
            let differ = differing_pixels(&a, &b);
            assert_eq!(
                differ, 0,
                "{shading:?}, {encoding:?}: {differ} of {drawn} differ"
            );
        }
    }
}
