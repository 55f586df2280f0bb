//! Exactness: the rasterization rules, shown against the ray-cast reference and exact oracles.

use crate::support::*;
use tegula::glam::{Vec2, Vec3};
use tegula::{
    compare, Bvh, Camera, Encoding, Framebuffer, Lights, RenderOptions, Renderer, Scene,
    SceneBuilder,
};

const TOL_PX: f64 = 1.0 / 256.0;

fn renderer(encoding: Encoding) -> Renderer {
    Renderer::new(RenderOptions {
        threads: 2,
        encoding,
        ..RenderOptions::default()
    })
    .unwrap()
}

struct Outcome {
    cmp: tegula::Comparison,
    /// Largest depth error relative to the allowance `32 ulp + 8 · slope / 256`.
    depth_ratio: f64,
}

/// Rasterizes and ray-casts a scene, and compares them with the rasterizer's partial mask.
fn raster_vs_raytrace(scene: &Scene, cam: &Camera, w: u32, h: u32, enc: Encoding) -> Outcome {
    let mut r = renderer(enc);
    let mut a = Framebuffer::new(w, h, true).unwrap();
    let mut b = Framebuffer::new(w, h, true).unwrap();
    r.render(scene, cam, &mut a).unwrap();
    r.raytrace(scene, &Bvh::build(scene), cam, &mut b).unwrap();
    let mask = r.partial_mask(scene, cam, w, h, TOL_PX).unwrap();
    let cmp = compare(&a, &b, Some(&mask)).unwrap();
    // Depth: f32 precision plus what snapping to 1/256 px can do to a plane of this slope
    // (slope estimated as the largest depth step to a 4-neighbour in the reference).
    let (da, db) = (a.depth.as_ref().unwrap(), b.depth.as_ref().unwrap());
    let mut ratio = 0.0f64;
    let (wi, hi) = (w as usize, h as usize);
    for y in 1..hi - 1 {
        for x in 1..wi - 1 {
            let i = y * wi + x;
            if mask[i] || da[i] >= 1.0 || db[i] >= 1.0 {
                continue;
            }
            let slope = [i - 1, i + 1, i - wi, i + wi]
                .iter()
                .filter(|&&j| db[j] < 1.0)
                .map(|&j| (db[j] as f64 - db[i] as f64).abs())
                .fold(0.0, f64::max);
            let ulp = (db[i].next_up() - db[i]) as f64;
            let allow = 32.0 * ulp + 8.0 * slope / 256.0;
            ratio = ratio.max((da[i] as f64 - db[i] as f64).abs() / allow);
        }
    }
    Outcome {
        cmp,
        depth_ratio: ratio,
    }
}

#[test]
fn rasterizer_matches_the_ray_caster_on_models_at_1080p() {
    let models = [
        "cube/cube.obj",
        "cornell_box/CornellBox-Original.obj",
        "teapot/teapot.obj",
        "spot/cow.obj",
        "spider/spider.obj",
        "stanford_bunny/stanford-bunny.obj",
        "armadillo/armadillo.obj",
        "nefertiti/nefertiti.obj",
        "living_room/living_room.obj",
        "classroom/classroom.obj",
    ];
    let mut ran = 0;
    for rel in models {
        let Some(p) = find_model(rel) else { continue };
        let s = load_spec(&p);
        let o = raster_vs_raytrace(&s, &spec_camera(&s), 1920, 1080, Encoding::Linear);
        let c = &o.cmp;
        eprintln!(
            "{rel}: covered {} | coverage mismatches {} partial, {} unexplained | depth max {:.2e} (ratio to allowance {:.2}) | colour: {} px differ (max {}) | PSNR {:.1} dB",
            c.covered.0, c.partial_mismatches, c.unexplained_mismatches, c.max_depth_error, o.depth_ratio, c.colour_mismatches, c.max_colour_error, c.psnr_db
        );
        assert_eq!(c.unexplained_mismatches, 0, "{rel}");
        assert!(
            o.depth_ratio <= 1.0,
            "{rel}: depth error beyond precision + snapping"
        );
        // Colour: the same shading from barycentrics computed two ways; only the final 8-bit
        // rounding may tip, by one level, on a handful of pixels.
        assert!(
            c.max_colour_error <= 1,
            "{rel}: colour differs by {}",
            c.max_colour_error
        );
        assert!(
            (c.colour_mismatches as f64) <= 1e-2 * c.both as f64,
            "{rel}: {} colour mismatches",
            c.colour_mismatches
        );
        ran += 1;
    }
    assert!(ran >= 5, "only {ran} models");
}

/// A camera looking down -z at the plane z = 0 from distance 1, with pixels of exactly
/// 1/256 world units: world (x, y, 0) lands on window pixel coordinate (W/2 + 256x, H/2 - 256y).
fn grid_camera(h: u32) -> Camera {
    let half_height = h as f32 / 2.0 / 256.0;
    Camera {
        eye: Vec3::new(0.0, 0.0, 1.0),
        target: Vec3::ZERO,
        up: Vec3::Y,
        fov_y_deg: (2.0 * half_height.atan()).to_degrees(),
        near: 0.5,
        far: 2.0,
    }
}

/// World point of window coordinate (x, y) in pixels for [`grid_camera`].
fn world(w: u32, h: u32, x: f64, y: f64) -> Vec3 {
    Vec3::new(
        ((x - w as f64 / 2.0) / 256.0) as f32,
        ((h as f64 / 2.0 - y) / 256.0) as f32,
        0.0,
    )
}

fn flat(tris: &[[(f64, f64); 3]], w: u32, h: u32) -> Scene {
    let mut b = SceneBuilder::new();
    for t in tris {
        let v = t.map(|(x, y)| b.vertex(world(w, h, x, y), None, None));
        b.triangle(v, 0);
    }
    b.build(Lights::scene_spec()).unwrap()
}

/// Coverage through the whole pipeline must equal the exact oracle on the intended sub-pixel
/// coordinates (which the grid camera makes representable).
fn assert_rules(tris: &[[(f64, f64); 3]], w: u32, h: u32, what: &str) {
    let s = flat(tris, w, h);
    let mut r = renderer(Encoding::Linear);
    let k = r.coverage_counts(&s, &grid_camera(h), w, h).unwrap();
    for py in 0..h as i64 {
        for px in 0..w as i64 {
            let want: u32 = tris
                .iter()
                .map(|t| {
                    let v = t.map(|(x, y)| {
                        (
                            ((x - (w / 2) as f64) * 256.0) as i32,
                            ((y - (h / 2) as f64) * 256.0) as i32,
                        )
                    });
                    let (sx, sy) = (
                        (px - (w / 2) as i64) * 256 + 128,
                        (py - (h / 2) as i64) * 256 + 128,
                    );
                    tegula::oracle::oracle_covers(v, sx, sy) as u32
                })
                .sum();
            assert_eq!(
                k[(py * w as i64 + px) as usize],
                want,
                "{what}: pixel {px},{py}"
            );
        }
    }
}

#[test]
fn top_left_rule_on_edges_through_pixel_centres() {
    let (w, h) = (40, 32);
    // Horizontal, vertical and diagonal edges exactly through pixel centres, both windings.
    let cases: Vec<(&str, [(f64, f64); 3])> = vec![
        ("right triangle", [(4.5, 4.5), (20.5, 4.5), (4.5, 20.5)]),
        ("flat top", [(6.5, 8.5), (30.5, 8.5), (18.5, 28.5)]),
        ("flat bottom", [(18.5, 3.5), (30.5, 23.5), (6.5, 23.5)]),
        (
            "vertical right edge",
            [(30.5, 2.5), (30.5, 29.5), (9.5, 15.5)],
        ),
        ("diagonal 45", [(2.5, 2.5), (25.5, 25.5), (25.5, 2.5)]),
    ];
    for (what, t) in cases {
        assert_rules(&[t], w, h, what);
        assert_rules(
            &[[t[0], t[2], t[1]]],
            w,
            h,
            &format!("{what} (other winding)"),
        );
    }
    // A square split along either diagonal: every sample inside exactly once, the left and top
    // sides in, the right and bottom out.
    let q = [(3.5, 3.5), (35.5, 3.5), (35.5, 27.5), (3.5, 27.5)];
    assert_rules(&[[q[0], q[1], q[2]], [q[0], q[2], q[3]]], w, h, "quad /");
    assert_rules(&[[q[0], q[1], q[3]], [q[1], q[2], q[3]]], w, h, "quad \\");
}

#[test]
fn moving_by_one_subpixel_changes_coverage_as_the_rules_say() {
    let (w, h) = (24, 24);
    let s = 1.0 / 256.0;
    for dx in [-s, 0.0, s] {
        for dy in [-s, 0.0, s] {
            // Left edge at x = 5.5 and top edge at y = 5.5 pass through pixel centres at rest.
            let t = [
                (5.5 + dx, 5.5 + dy),
                (19.5 + dx, 5.5 + dy),
                (5.5 + dx, 19.5 + dy),
            ];
            assert_rules(&[t], w, h, &format!("shift {dx},{dy}"));
            let s3 = flat(&[t], w, h);
            let mut r = renderer(Encoding::Linear);
            let k = r.coverage_counts(&s3, &grid_camera(h), w, h).unwrap();
            // The sample of pixel (5, 10) sits on the left edge at rest: covered at rest and
            // when the edge moves left, not when it moves right by 1/256 px.
            assert_eq!(k[10 * w as usize + 5], (dx <= 0.0) as u32, "shift {dx}");
            // Pixel (10, 5) on the top edge likewise with dy.
            assert_eq!(k[5 * w as usize + 10], (dy <= 0.0) as u32, "shift {dy}");
        }
    }
}

/// A mesh finer than the pixel grid (cells of 0.37 px, corners jittered on the 1/256 grid):
/// most of its triangles cover no pixel centre, a tenth of them with a non-empty pixel box, and
/// the front end drops those too; but every centre
/// the exact oracle puts in a triangle is still covered, by that one.
#[test]
fn sub_pixel_meshes_lose_no_sample_when_uncovered_triangles_are_dropped() {
    let (w, h) = (32, 24);
    let mut seed = tegula::demo::Lcg::new(7u64);
    let mut rnd = || seed.next_f32() as f64;
    let (n, cell) = (40, 0.37);
    let snap = |v: f64| (v * 256.0).round() / 256.0;
    let corners: Vec<Vec<(f64, f64)>> = (0..=n)
        .map(|j| {
            (0..=n)
                .map(|i| {
                    let jitter = |k: i32| if k == 0 || k == n { 0.0 } else { 0.1 };
                    let x = 6.3 + i as f64 * cell + (rnd() - 0.5) * 2.0 * jitter(i);
                    let y = 4.1 + j as f64 * cell + (rnd() - 0.5) * 2.0 * jitter(j);
                    (snap(x), snap(y))
                })
                .collect()
        })
        .collect();
    let mut tris = Vec::new();
    for j in 0..n as usize {
        for i in 0..n as usize {
            let (a, b) = (corners[j][i], corners[j][i + 1]);
            let (c, d) = (corners[j + 1][i + 1], corners[j + 1][i]);
            tris.push([a, b, c]);
            tris.push([a, c, d]);
        }
    }
    assert_rules(&tris, w, h, "sub-pixel mesh");
    let mut r = renderer(Encoding::Linear);
    let mut fb = Framebuffer::new(w, h, false).unwrap();
    let st = r
        .render(&flat(&tris, w, h), &grid_camera(h), &mut fb)
        .unwrap();
    assert!(
        st.front.uncovered > tris.len() as u64 / 20,
        "{} of {} dropped",
        st.front.uncovered,
        tris.len()
    );
}

/// dEQP fill_rules style: rotated quads split in two (both diagonals), corners pushed along
/// their view rays by random depths ("projected": w from 0.1 to 4), counted additively.
#[test]
fn rotated_projected_quads_cover_each_sample_once() {
    let (w, h) = (96, 72);
    let cam = Camera {
        eye: Vec3::new(0.0, 0.0, 1.0),
        target: Vec3::ZERO,
        up: Vec3::Y,
        fov_y_deg: 60.0,
        near: 0.05,
        far: 10.0,
    };
    let mut seed = tegula::demo::Lcg::new(12345u64);
    let mut rnd = || seed.next_f32();
    for rev in [false, true] {
        for iter in 0..8 {
            let mut b = SceneBuilder::new();
            for gy in 0..4 {
                for gx in 0..4 {
                    let c = Vec2::new(-0.45 + gx as f32 * 0.3, -0.33 + gy as f32 * 0.22);
                    let a = rnd() * std::f32::consts::TAU;
                    let r = 0.1;
                    let corner = |k: f32, d: f32| {
                        let ang = a + k * std::f32::consts::FRAC_PI_2;
                        let p = c + Vec2::new(ang.cos(), ang.sin()) * r;
                        // On the ray through p at distance ~d from the eye.
                        let dir = Vec3::new(p.x, p.y, -1.0);
                        cam.eye + dir * d
                    };
                    let v: Vec<u32> = (0..4)
                        .map(|k| b.vertex(corner(k as f32, 0.1 + rnd() * 3.9), None, None))
                        .collect();
                    if rev {
                        b.triangle([v[0], v[1], v[3]], 0);
                        b.triangle([v[1], v[2], v[3]], 0);
                    } else {
                        b.triangle([v[0], v[1], v[2]], 0);
                        b.triangle([v[0], v[2], v[3]], 0);
                    }
                }
            }
            let s = b.build(Lights::scene_spec()).unwrap();
            let mut r = renderer(Encoding::Linear);
            let k = r.coverage_counts(&s, &cam, w, h).unwrap();
            assert!(
                k.iter().all(|&c| c <= 1),
                "overdraw (iteration {iter}, reversed {rev})"
            );
            assert!(k.iter().filter(|&&c| c == 1).count() > 500);
        }
    }
}

/// Fans of slivers (piglit overdraw): many thin triangles around a random centre inside a
/// rectangle, the rim walked at random sub-pixel steps. Every sample inside is hit once.
#[test]
fn fans_of_slivers_are_watertight() {
    let (w, h) = (64, 48);
    let cam = grid_camera(h);
    let mut seed = tegula::demo::Lcg::new(99u64);
    let mut rnd = || seed.next_f32() as f64;
    for _ in 0..10 {
        let c = (10.0 + rnd() * 44.0, 8.0 + rnd() * 32.0);
        // Rim: the rectangle [2, 62] x [2, 46] in random steps, its corners included.
        let (x0, y0, x1, y1) = (2.0, 2.0, 62.0, 46.0);
        let per = 2.0 * ((x1 - x0) + (y1 - y0));
        let mut rim = vec![0.0, (x1 - x0) / per, 0.5, 1.0 - (y1 - y0) / per];
        let mut t = 0.0;
        while t < 1.0 {
            rim.push(t);
            t += rnd() * 0.02;
        }
        rim.sort_by(f64::total_cmp);
        rim.dedup();
        let point = |t: f64| {
            let per = 2.0 * ((x1 - x0) + (y1 - y0));
            let mut d = t * per;
            for (a, b, len) in [
                ((x0, y0), (x1, y0), x1 - x0),
                ((x1, y0), (x1, y1), y1 - y0),
                ((x1, y1), (x0, y1), x1 - x0),
                ((x0, y1), (x0, y0), y1 - y0),
            ] {
                if d <= len {
                    let f = d / len;
                    return (a.0 + (b.0 - a.0) * f, a.1 + (b.1 - a.1) * f);
                }
                d -= len;
            }
            (x0, y0)
        };
        let tris: Vec<[(f64, f64); 3]> = (0..rim.len())
            .map(|i| [c, point(rim[i]), point(rim[(i + 1) % rim.len()])])
            .collect();
        let s = flat(&tris, w, h);
        let mut r = renderer(Encoding::Linear);
        let k = r.coverage_counts(&s, &cam, w, h).unwrap();
        for py in 0..h as usize {
            for px in 0..w as usize {
                let (sx, sy) = (px as f64 + 0.5, py as f64 + 0.5);
                let inside = sx > x0 + 0.01 && sx < x1 - 0.01 && sy > y0 + 0.01 && sy < y1 - 0.01;
                if inside {
                    assert_eq!(k[py * w as usize + px], 1, "pixel {px},{py}");
                } else {
                    assert!(k[py * w as usize + px] <= 1);
                }
            }
        }
    }
}

/// A checkerboard plane receding to the horizon: perspective-correct texture coordinates agree
/// with the ray caster's exact hit points where the texture is magnified.
#[test]
fn perspective_correct_texturing_matches_the_ray_caster() {
    let (s, cam) = checker_ground();
    let (w, h) = (320, 240);
    let o = raster_vs_raytrace(&s, &cam, w, h, Encoding::Linear);
    assert_eq!(o.cmp.unexplained_mismatches, 0);
    // An affine (non-perspective) interpolation would be off by many texels here; perspective-
    // correct barycentrics from f32 planes differ from the exact hits by far less than a texel.
    let mut r = renderer(Encoding::Linear);
    let (mut a, mut bb) = (
        Framebuffer::new(w, h, true).unwrap(),
        Framebuffer::new(w, h, true).unwrap(),
    );
    r.render(&s, &cam, &mut a).unwrap();
    r.raytrace(&s, &Bvh::build(&s), &cam, &mut bb).unwrap();
    // The lower half of the image: texels larger than pixels.
    let mut worst = 0u8;
    let mut differ = 0;
    // The lower 40% of the image, where a texel covers more than a pixel (further up, texels
    // shrink below a pixel and bilinear sampling without mipmaps aliases, for any renderer).
    let y0 = h as usize * 3 / 5;
    for y in y0..h as usize {
        for x in 0..w as usize {
            let i = y * w as usize + x;
            let d = (0..3)
                .map(|c| a.color[i][c].abs_diff(bb.color[i][c]))
                .max()
                .unwrap();
            worst = worst.max(d);
            differ += (d > 0) as usize;
        }
    }
    eprintln!(
        "checkerboard: {differ} of {} px differ, by at most {worst}",
        w as usize * (h as usize - y0)
    );
    assert!(worst <= 1, "largest difference {worst}");
}

#[test]
fn far_from_the_origin_renders_like_at_the_origin() {
    // Translating model and camera by T gives bit-identical images when the translated
    // coordinates are what the reference uses: positions p' = fl(p + T), reference p' - T
    // (exact), so the eye-relative coordinates are the same bits.
    let p = find_model("spot/cow.obj").unwrap();
    let base = load_spec(&p);
    let cam0 = spec_camera(&base);
    for (t, near_original) in [
        (Vec3::new(1e5, -2e5, 3e5), true),
        (Vec3::new(-3.3e6, 1.7e6, 9.1e5), false),
    ] {
        let far_pos: Vec<Vec3> = base.positions.iter().map(|&q| q + t).collect();
        let back = |q: Vec3| (q.as_dvec3() - t.as_dvec3()).as_vec3();
        let mut reference = base.clone();
        reference.positions = far_pos.iter().map(|&q| back(q)).collect();
        reference.normals = tegula::Normals::PerTriangle(tegula::face_normals(
            &reference.positions,
            &reference.triangles,
        ));
        let mut far = base.clone();
        far.positions = far_pos;
        far.normals = reference.normals.clone();
        let cam_far = Camera {
            eye: cam0.eye + t,
            target: cam0.target + t,
            ..cam0
        };
        let cam_ref = Camera {
            eye: back(cam_far.eye),
            target: back(cam_far.target),
            ..cam0
        };
        let a = render(&far, &cam_far, 480, 270, 2, 64);
        let b = render(&reference, &cam_ref, 480, 270, 2, 64);
        assert!(
            a.color == b.color && a.depth == b.depth,
            "translation {t} changed the image"
        );
        // And at 1e5 (f32 spacing 1/128 there, the cow is 1.5 units tall) the reference is the
        // original up to that rounding: only a thin band of edge pixels may differ. At 3e6 the
        // spacing is 1/4 unit, and the rounded model is a different shape.
        if !near_original {
            continue;
        }
        let c = render(&base, &cam0, 480, 270, 2, 64);
        let cov = |f: &Framebuffer| {
            f.depth
                .as_ref()
                .unwrap()
                .iter()
                .map(|&d| d < 1.0)
                .collect::<Vec<_>>()
        };
        let diff = cov(&b)
            .iter()
            .zip(cov(&c))
            .filter(|(x, y)| **x != *y)
            .count();
        let total = cov(&c).iter().filter(|&&x| x).count();
        eprintln!(
            "translation {t}: {diff} of {total} covered px differ from the untranslated model"
        );
        assert!(diff * 20 < total, "{diff} of {total}");
    }
}
