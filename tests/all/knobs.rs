//! The speed/accuracy knobs: sub-pixel bits, depth formats, multisampling, and the supersampled
//! ray-cast reference they are measured against.

use crate::support::*;
use glam::{Vec2, Vec3};
use tegula::{
    Bvh, Camera, DepthFormat, DirectionalLight, Encoding, Framebuffer, Lights, Material,
    RenderOptions, Renderer, SceneBuilder, Shading,
};

fn base() -> RenderOptions {
    RenderOptions {
        encoding: Encoding::Linear,
        background: [0, 0, 0, 0],
        ..RenderOptions::default()
    }
}

fn front_light() -> Lights {
    Lights {
        ambient: Vec3::ZERO,
        directional: vec![DirectionalLight {
            direction: Vec3::Z,
            color: Vec3::ONE,
        }],
        points: vec![],
    }
}

fn cam(z: f32, near: f32, far: f32) -> Camera {
    Camera {
        eye: Vec3::new(0.0, 0.0, z),
        target: Vec3::ZERO,
        up: Vec3::Y,
        fov_y_deg: 40.0,
        near,
        far,
    }
}

/// A quad `[x0, x1] × [y0, y1]` at depth `z`, facing +z, all corners with normal `n`.
fn quad(b: &mut SceneBuilder, x: [f32; 2], y: [f32; 2], z: f32, n: Vec3, m: u32) {
    let v: Vec<u32> = [(x[0], y[0]), (x[1], y[0]), (x[1], y[1]), (x[0], y[1])]
        .iter()
        .map(|&(x, y)| b.vertex(Vec3::new(x, y, z), Some(n), None))
        .collect();
    b.triangle([v[0], v[1], v[2]], m);
    b.triangle([v[0], v[2], v[3]], m);
}

/// The lecture's pitfall: averaging g-buffer normals under multisampling lights a crease as if
/// it were flat. Two halves tilted ±53° about the view axis are lit 0.6 each; their mean normal
/// faces the light (1.0). On an odd-width target the crease runs through pixel centres, so
/// two of the four rotated-grid samples land on each side.
#[test]
fn multisampling_lights_samples_and_never_averages_normals() {
    let mut b = SceneBuilder::new();
    let m = b.material(Material::diffuse("grey", Vec3::splat(0.8)));
    let (nl, nr) = (Vec3::new(0.8, 0.0, 0.6), Vec3::new(-0.8, 0.0, 0.6));
    quad(&mut b, [-1.0, 0.0], [-1.0, 1.0], 0.0, nl, m);
    quad(&mut b, [0.0, 1.0], [-1.0, 1.0], 0.0, nr, m);
    let s = b.build(front_light()).unwrap();
    let c = cam(5.0, 0.5, 20.0);
    let (w, h) = (63, 41);
    let one = render_with(&s, &c, w, h, base());
    let four = render_with(
        &s,
        &c,
        w,
        h,
        RenderOptions {
            samples: 4,
            ..base()
        },
    );
    let px = |fb: &Framebuffer, x: u32, y: u32| fb.color[(y * w + x) as usize];
    let lit = (0.48f32 * 255.0).round() as u8;
    // Interior, left, crease and right: all lit 0.6 · 0.8, never the averaged normal's 0.8.
    for x in [26, 31, 36] {
        assert_eq!(px(&four, x, 20), [lit, lit, lit, 255], "x = {x}");
        assert_eq!(px(&one, x, 20), [lit, lit, lit, 255], "x = {x}");
    }
    // Silhouettes: partly covered pixels blend with the background in colour and alpha with
    // multisampling; a single sample is all or nothing.
    let partial = |fb: &Framebuffer| {
        fb.color
            .iter()
            .filter(|p| p[0] > 0 && p[0] < lit && p[3] > 0 && p[3] < 255)
            .count()
    };
    assert_eq!(partial(&one), 0);
    assert!(
        partial(&four) > 20,
        "{} edge pixels blended",
        partial(&four)
    );
    for p in &four.color {
        // Alpha is coverage and colour is coverage times the lit colour over black.
        if p[3] > 0 {
            let want = lit as f32 * p[3] as f32 / 255.0;
            assert!((p[0] as f32 - want).abs() <= 1.0, "{p:?}");
        }
    }
}

#[test]
fn multisampled_images_do_not_depend_on_threads_tiles_or_shading() {
    let (s, c) = tegula::demo::demo_scene();
    let o = RenderOptions {
        samples: 4,
        ..base()
    };
    let a = render_with(&s, &c, 200, 120, o.clone());
    for (threads, tile, shading) in [
        (1, 64, Shading::Deferred),
        (2, 16, Shading::Deferred),
        (3, 32, Shading::Forward),
    ] {
        let b = render_with(
            &s,
            &c,
            200,
            120,
            RenderOptions {
                threads,
                tile_size: Some(tile),
                shading,
                ..o.clone()
            },
        );
        assert!(
            a.color == b.color,
            "{threads} threads, tile {tile}, {shading:?}"
        );
        assert!(a.depth == b.depth);
    }
    // And it is an anti-aliased version of the one-sample image: same interior colours.
    let one = render_with(&s, &c, 200, 120, base());
    let same = a
        .color
        .iter()
        .zip(&one.color)
        .filter(|(x, y)| x == y)
        .count();
    assert!(
        same > a.color.len() / 2,
        "{same} of {} pixels",
        a.color.len()
    );
    assert!(same < a.color.len(), "multisampling changed nothing");
}

/// Two surfaces 0.05 apart at distance 100 (near 0.1, far 1000): their window depths differ by
/// 5e-7, below one step of a 16-bit buffer (1.5e-5) but above a 24-bit step (6e-8) and float
/// precision. The far quad is drawn first, so wherever a format cannot tell them apart the far
/// one stays (LESS fails on equal depth).
#[test]
fn depth_formats_resolve_close_surfaces_as_their_precision_allows() {
    let mut b = SceneBuilder::new();
    let (red, green) = red_and_green(&mut b);
    quad(&mut b, [-90.0, 90.0], [-60.0, 60.0], -100.0, Vec3::Z, red);
    quad(&mut b, [-90.0, 90.0], [-60.0, 60.0], -99.95, Vec3::Z, green);
    let s = b.build(front_light()).unwrap();
    let c = cam(0.0, 0.1, 1000.0);
    let c = Camera {
        target: Vec3::new(0.0, 0.0, -1.0),
        ..c
    };
    let (w, h) = (96, 64);
    for fmt in [
        DepthFormat::D16,
        DepthFormat::D24,
        DepthFormat::D32f,
        DepthFormat::D32fRev,
    ] {
        let fb = render_with(
            &s,
            &c,
            w,
            h,
            RenderOptions {
                depth: fmt,
                ..base()
            },
        );
        let red_px = fb.color.iter().filter(|p| p[0] > 0).count();
        let green_px = fb.color.iter().filter(|p| p[1] > 0).count();
        assert_eq!(
            red_px + green_px,
            (w * h) as usize,
            "{fmt:?}: the quads fill the view"
        );
        if fmt == DepthFormat::D16 {
            assert!(
                red_px > (w * h / 2) as usize,
                "{fmt:?}: {red_px} far pixels"
            );
        } else {
            assert_eq!(red_px, 0, "{fmt:?}");
        }
        // Stored depth converts back to the view distance of the near quad (at the centre, the
        // view axis), as precisely as the format stores it.
        let d = fb.depth.as_ref().unwrap()[(h / 2 * w + w / 2) as usize];
        let view = fmt.to_view_depth(d, c.near, c.far);
        let tol = if fmt == DepthFormat::D16 { 2.0 } else { 0.01 };
        assert!((view - 99.95).abs() < tol, "{fmt:?}: {view}");
        if fmt == DepthFormat::D32fRev {
            assert!(d < 0.0, "reversed-Z stores negated values: {d}");
        }
    }
}

/// Reversed-Z keeps float precision at the far end: at near/far = 1e-6 and about 1 km away,
/// surfaces 1 m apart are resolved, which standard float depth cannot (window depth changes by
/// 1e-8 per metre there, a sixth of its ulp). The planes are slanted so that depth varies across
/// the image and rounding goes both ways.
#[test]
fn reversed_z_separates_what_standard_float_depth_cannot() {
    let mut b = SceneBuilder::new();
    let (red, green) = red_and_green(&mut b);
    for (z, m) in [(-1000.0, red), (-999.0, green)] {
        let v: Vec<u32> = [
            (-600.0, -400.0),
            (600.0, -400.0),
            (600.0, 400.0),
            (-600.0, 400.0),
        ]
        .iter()
        .map(|&(x, y): &(f32, f32)| b.vertex(Vec3::new(x, y, z + 0.3 * x), Some(Vec3::Z), None))
        .collect();
        b.triangle([v[0], v[1], v[2]], m);
        b.triangle([v[0], v[2], v[3]], m);
    }
    let s = b.build(front_light()).unwrap();
    let c = Camera {
        target: Vec3::new(0.0, 0.0, -1.0),
        ..cam(0.0, 0.01, 10_000.0)
    };
    let count = |fmt| {
        let fb = render_with(
            &s,
            &c,
            64,
            48,
            RenderOptions {
                depth: fmt,
                ..base()
            },
        );
        fb.color.iter().filter(|p| p[0] > 0).count()
    };
    assert_eq!(count(DepthFormat::D32fRev), 0);
    assert!(
        count(DepthFormat::D32f) > 0,
        "standard float depth resolved 1 m at 1 km"
    );
}

#[test]
fn four_subpixel_bits_stay_watertight_but_move_edges() {
    // A jittered grid that covers the view: at either precision every pixel is hit exactly
    // once (no cracks, no double hits on shared edges).
    let mut b = SceneBuilder::new();
    let m = b.material(Material::diffuse("grey", Vec3::splat(0.5)));
    let n = 23;
    let mut ids = vec![];
    for j in 0..=n {
        for i in 0..=n {
            let jit = |k: usize| {
                if i % n == 0 || j % n == 0 {
                    0.0
                } else {
                    ((i * 37 + j * 11 + k * 5) % 13) as f32 / 13.0 - 0.5
                }
            };
            let x = -4.0 + 8.0 * (i as f32 + 0.4 * jit(0)) / n as f32;
            let y = -3.0 + 6.0 * (j as f32 + 0.4 * jit(1)) / n as f32;
            ids.push(b.vertex(Vec3::new(x, y, 0.0), Some(Vec3::Z), None));
        }
    }
    for j in 0..n {
        for i in 0..n {
            let v = |di: usize, dj: usize| ids[(j + dj) * (n + 1) + i + di];
            b.triangle([v(0, 0), v(1, 0), v(1, 1)], m);
            b.triangle([v(0, 0), v(1, 1), v(0, 1)], m);
        }
    }
    let grid = b.build(front_light()).unwrap();
    let gc = cam(5.0, 0.5, 20.0);
    for bits in [4, 8] {
        let mut r = Renderer::new(RenderOptions {
            subpixel_bits: bits,
            ..base()
        })
        .unwrap();
        let counts = r.coverage_counts(&grid, &gc, 301, 199).unwrap();
        assert!(counts.iter().all(|&n| n == 1), "{bits} bits");
    }
    let p = find_model("spot/cow.obj").unwrap();
    let s = load_spec(&p);
    let c = spec_camera(&s);
    let a = render_with(&s, &c, 320, 180, base());
    let b = render_with(
        &s,
        &c,
        320,
        180,
        RenderOptions {
            subpixel_bits: 4,
            ..base()
        },
    );
    assert!(a.color != b.color, "snapping to 1/16 px changed nothing");
    let cov = |f: &Framebuffer| f.color.iter().filter(|p| p[3] == 255).count() as i64;
    assert!(
        (cov(&a) - cov(&b)).abs() < cov(&a) / 100,
        "coverage moved by > 1%"
    );
}

#[test]
fn bad_knob_values_are_refused() {
    for o in [
        RenderOptions {
            subpixel_bits: 3,
            ..base()
        },
        RenderOptions {
            subpixel_bits: 9,
            ..base()
        },
        RenderOptions {
            samples: 2,
            ..base()
        },
        RenderOptions {
            samples: 0,
            ..base()
        },
    ] {
        assert!(Renderer::new(o).is_err());
    }
}

/// The reference: with one ray per pixel it is the ray caster; with many it converges on the
/// pixel's mean, and on a uniformly lit plane every ray sees the same colour.
#[test]
fn supersampled_reference_is_the_ray_caster_averaged() {
    let (s, c) = tegula::demo::demo_scene();
    let bvh = Bvh::build(&s);
    let o = RenderOptions {
        background: [0, 0, 0, 255],
        ..base()
    };
    let mut r = Renderer::new(o).unwrap();
    let (w, h) = (160, 90);
    let mut one = Framebuffer::new(w, h, true).unwrap();
    r.raytrace(&s, &bvh, &c, &mut one).unwrap();
    let mut refr = Framebuffer::new(w, h, true).unwrap();
    let view = r.reference_into(&s, &bvh, &c, refr.target(), 1).unwrap();
    assert!(one.color == refr.color);
    assert_eq!(view.len(), (w * h) as usize);
    // View depth = the ray caster's window depth, linearised.
    let d = one.depth.as_ref().unwrap();
    for (i, &v) in view.iter().enumerate() {
        if d[i] < 1.0 {
            let lin = DepthFormat::D32f.to_view_depth(d[i], c.near, c.far);
            assert!((lin - v as f64).abs() < 1e-3 * v as f64, "{lin} vs {v}");
        } else {
            assert!(v.is_nan());
        }
    }
    assert!(r.reference_into(&s, &bvh, &c, refr.target(), 0).is_err());
    assert!(r.reference_into(&s, &bvh, &c, refr.target(), 65).is_err());

    // A front-lit flat quad: interior pixels equal at 1 and 4×4 rays; edges get fractional
    // alpha from the rays that miss.
    let mut b = SceneBuilder::new();
    let m = b.material(Material::diffuse("grey", Vec3::splat(0.5)));
    quad(&mut b, [-1.0, 1.0], [-0.7, 0.6], 0.0, Vec3::Z, m);
    let s = b.build(front_light()).unwrap();
    let c = cam(5.0, 0.5, 20.0);
    let bvh = Bvh::build(&s);
    let mut r = Renderer::new(base()).unwrap();
    let mut a = Framebuffer::new(w, h, true).unwrap();
    let mut b = Framebuffer::new(w, h, true).unwrap();
    r.reference_into(&s, &bvh, &c, a.target(), 1).unwrap();
    r.reference_into(&s, &bvh, &c, b.target(), 4).unwrap();
    let centre = ((h / 2) * w + w / 2) as usize;
    assert_eq!(a.color[centre], b.color[centre]);
    assert_eq!(b.color[centre], [128, 128, 128, 255]);
    let fractional = b.color.iter().filter(|p| p[3] > 0 && p[3] < 255).count();
    assert!(fractional > 100, "{fractional} edge pixels");
    let _ = Vec2::ZERO;
}

/// The knob error metrics see what they should: multisampling lowers colour and coverage error
/// against the reference, 16-bit depth raises depth error, and the default is near the floor.
#[test]
fn knob_errors_against_the_reference_move_the_right_way() {
    let p = find_model("spot/cow.obj").unwrap();
    let s = load_spec(&p);
    let c = spec_camera(&s);
    let (w, h) = (240, 135);
    let bvh = Bvh::build(&s);
    let mut r = Renderer::new(base()).unwrap();
    let mut reference = Framebuffer::new(w, h, false).unwrap();
    let view = r
        .reference_into(&s, &bvh, &c, reference.target(), 6)
        .unwrap();
    let err = |o: RenderOptions| {
        let fb = render_with(&s, &c, w, h, o.clone());
        tegula::reference_error(&fb, o.depth, &c, &reference, &view).unwrap()
    };
    let d = err(base());
    let msaa = err(RenderOptions {
        samples: 4,
        ..base()
    });
    let d16 = err(RenderOptions {
        depth: DepthFormat::D16,
        ..base()
    });
    let rev = err(RenderOptions {
        depth: DepthFormat::D32fRev,
        ..base()
    });
    assert!(msaa.rmse < 0.8 * d.rmse, "{} vs {}", msaa.rmse, d.rmse);
    assert!(msaa.coverage_error < 0.6 * d.coverage_error);
    assert!(
        d16.depth_error > 5.0 * d.depth_error,
        "{} vs {}",
        d16.depth_error,
        d.depth_error
    );
    assert!(rev.depth_error <= d.depth_error * 1.5);
    // The default's depth error is vertex snapping (1/512 px) times the depth slope: a small
    // fraction of a pixel's footprint (the scene's radius spans ~100 pixels here).
    let size = s.bounds.unwrap().radius() as f64;
    assert!(d.depth_error < 1e-4 * size, "{}", d.depth_error);
}

#[test]
fn the_full_gbuffer_costs_bytes_but_never_changes_the_image() {
    // A textured model, flat-shaded ones with one and with several materials (emissive in
    // the Cornell box), and a smooth one: the lean layout shades flat triangles straight from
    // the visibility buffer, one colour per triangle, and smooth ones in the fused one-light
    // pass (no g-buffer), the full one through the g-buffer, per pixel.
    for (model, glow) in [
        ("spot/cow.obj", false),
        ("spider/spider.obj", false),
        ("cube/cube.obj", false),
        ("cube/cube.obj", true),
        ("cornell_box/CornellBox-Original.obj", false),
        ("teapot/teapot.obj", false),
    ] {
        let mut s = load_spec(&find_model(model).unwrap());
        if glow {
            for (k, m) in s.materials.iter_mut().enumerate() {
                m.emissive = Vec3::new(0.1 * k as f32, 0.05, 0.0);
            }
        }
        let c = spec_camera(&s);
        let mut lean = Renderer::new(base()).unwrap();
        let mut full = Renderer::new(RenderOptions {
            full_gbuffer: true,
            ..base()
        })
        .unwrap();
        let (mut a, mut b) = (
            Framebuffer::new(200, 120, true).unwrap(),
            Framebuffer::new(200, 120, true).unwrap(),
        );
        let sa = lean.render(&s, &c, &mut a).unwrap();
        let sb = full.render(&s, &c, &mut b).unwrap();
        assert!(a.color == b.color && a.depth == b.depth, "{model}");
        assert!(sa.gbuffer_bytes_per_pixel < sb.gbuffer_bytes_per_pixel);
    }
}

#[test]
fn gbuffer_bytes_count_what_the_tiles_filled() {
    use tegula::oracle::GBufferLayout;
    let s = load_spec(&find_model("spider/spider.obj").unwrap());
    let c = spec_camera(&s);
    let bytes = |s: &tegula::Scene, opts: RenderOptions| {
        let mut r = Renderer::new(opts).unwrap();
        let mut fb = Framebuffer::new(200, 120, false).unwrap();
        r.render(s, &c, &mut fb).unwrap().gbuffer_bytes_per_pixel
    };
    // One directional light on smooth normals: the fused pass shades every tile straight from
    // depth and visibility, filling no g-buffer.
    assert_eq!(bytes(&s, base()), 8);
    // Every channel forced: no tile can take the fused pass.
    let full = RenderOptions {
        full_gbuffer: true,
        ..base()
    };
    assert_eq!(bytes(&s, full), GBufferLayout::full().bytes_per_pixel());
    // A point light at the eye that reaches the model: normals and view depth, in a g-buffer.
    let mut lit = s.clone();
    lit.lights.points.push(tegula::PointLight {
        position: c.eye,
        color: Vec3::ONE,
        intensity: 1.0,
        radius: 1e3 * (c.eye - c.target).length(),
    });
    let layout = GBufferLayout::for_scene(&lit);
    assert!(layout.view_depth && layout.bytes_per_pixel() > 8);
    assert_eq!(bytes(&lit, base()), layout.bytes_per_pixel());
}
