//! Run-time SIMD dispatch never changes the image: the AVX-512 and AVX2 tiers of the kernels and
//! `wide`'s baseline give the same bytes, colour and depth, on every kind of scene and knob.
//! (On a CPU without them the runs take the widest level it has, and check nothing new.)

use crate::support::*;
use tegula::{DepthFormat, Encoding, Filter, LoadOptions, RenderOptions, Shading, Simd};

#[test]
fn every_simd_level_renders_the_same_bytes() {
    eprintln!(
        "levels on this CPU: {:?}",
        Simd::ALL.map(|s| (s.name(), s.level().name()))
    );
    let spec = |rel: &str| {
        let s = load_spec(&find_model(rel).unwrap());
        let c = spec_camera(&s);
        (s, c)
    };
    let materials = |rel: &str| {
        let s = tegula::load_obj(find_model(rel).unwrap(), &LoadOptions::default())
            .unwrap()
            .scene;
        let c = spec_camera(&s);
        (s, c)
    };
    let mut lit = materials("teapot/teapot.obj");
    let b = lit.0.bounds.unwrap();
    lit.0.lights.points = tegula::demo::scatter_lights(&b, 200, b.radius() * 0.2, 3);
    let scenes = [
        ("cube (spec)", spec("cube/cube.obj")),
        ("spider (spec, smooth normals)", spec("spider/spider.obj")),
        (
            "cornell box (materials)",
            materials("cornell_box/CornellBox-Original.obj"),
        ),
        ("spot (texture)", materials("spot/cow.obj")),
        (
            "transparency",
            materials("transparency_d_tr/tr-and-d-issue-43.obj"),
        ),
        ("teapot + 200 point lights", lit),
        ("demo", tegula::demo::demo_scene()),
    ];
    let bg = [40, 60, 80, 255];
    let base = RenderOptions {
        threads: 2,
        background: bg,
        ..RenderOptions::default()
    };
    let knobs = [
        ("default", base.clone()),
        (
            "sRGB, 16 px tiles",
            RenderOptions {
                encoding: Encoding::Srgb,
                tile_size: Some(16),
                ..base.clone()
            },
        ),
        (
            "d16, 4 sub-pixel bits",
            RenderOptions {
                depth: DepthFormat::D16,
                subpixel_bits: 4,
                ..base.clone()
            },
        ),
        (
            "4x MSAA, reversed-Z",
            RenderOptions {
                samples: 4,
                depth: DepthFormat::D32fRev,
                ..base.clone()
            },
        ),
        (
            "forward, mip",
            RenderOptions {
                shading: Shading::Forward,
                filter: Filter::Mip,
                ..base.clone()
            },
        ),
    ];
    for (name, (scene, cam)) in &scenes {
        for (knob, o) in &knobs {
            // Odd sizes: tiles and 8-pixel groups cut at the right and bottom edges.
            let (w, h) = (301, 187);
            let auto = render_with(scene, cam, w, h, o.clone());
            for simd in [Simd::Avx2, Simd::Baseline] {
                let other = render_with(scene, cam, w, h, RenderOptions { simd, ..o.clone() });
                let differ = differing_pixels(&auto, &other);
                assert_eq!(
                    differ, 0,
                    "{name}, {knob}, {simd:?}: {differ} pixels differ"
                );
                let bits = |d: &Option<Vec<f32>>| {
                    d.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>()
                };
                let same_depth = bits(&auto.depth) == bits(&other.depth);
                assert!(same_depth, "{name}, {knob}, {simd:?}: depth differs");
            }
            assert!(
                auto.color.iter().any(|&p| p != bg),
                "{name}, {knob}: nothing drawn"
            );
        }
    }
}
