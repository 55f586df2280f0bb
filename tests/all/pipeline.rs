//! Whole-pipeline properties: watertight shared edges (through clipping too), nearest fragment
//! wins, and NaN/degenerate input never reaching the image.

use crate::support;
use tegula::glam::{Vec2, Vec3};
use tegula::{Camera, Lights, Material, RenderOptions, Renderer, Scene, SceneBuilder};

fn cam(eye: Vec3, target: Vec3, near: f32, far: f32) -> Camera {
    Camera {
        eye,
        target,
        up: Vec3::Y,
        fov_y_deg: 60.0,
        near,
        far,
    }
}

fn counts(scene: &Scene, c: &Camera, w: u32, h: u32, tile: u32) -> Vec<u32> {
    let mut r = Renderer::new(RenderOptions {
        tile_size: Some(tile),
        threads: 2,
        ..RenderOptions::default()
    })
    .unwrap();
    r.coverage_counts(scene, c, w, h).unwrap()
}

/// A fan of `n` triangles around `c` on a circle of radius `r` in the plane z = 0, with random
/// angular steps (piglit's overdraw test, in world space).
fn fan(c: Vec2, r: f32, n: usize, seed: u64) -> Scene {
    let mut b = SceneBuilder::new();
    let mut s = tegula::demo::Lcg::new(seed);
    let mut rnd = || s.next_f32();
    let centre = b.vertex(c.extend(0.0), Some(Vec3::Z), None);
    let mut angles: Vec<f32> = (0..n).map(|_| rnd()).collect();
    angles.sort_by(f32::total_cmp);
    let rim: Vec<u32> = angles
        .iter()
        .map(|a| {
            let a = a * std::f32::consts::TAU;
            b.vertex(
                (c + Vec2::new(a.cos(), a.sin()) * r).extend(0.0),
                Some(Vec3::Z),
                None,
            )
        })
        .collect();
    for i in 0..n {
        b.triangle([centre, rim[i], rim[(i + 1) % n]], 0);
    }
    b.build(Lights::scene_spec()).unwrap()
}

#[test]
fn fan_covering_the_screen_covers_every_pixel_exactly_once() {
    let c = cam(Vec3::new(0.0, 0.0, 2.0), Vec3::ZERO, 0.1, 10.0);
    for (seed, r) in [(1, 3.0), (2, 50.0), (3, 5000.0)] {
        // Radius 5000 at distance 2 reaches far beyond the guard band: clipped, never dropped.
        let s = fan(Vec2::new(0.13, -0.07), r, 97, seed);
        for tile in [16, 64] {
            let k = counts(&s, &c, 173, 111, tile);
            let bad: Vec<usize> = (0..k.len()).filter(|&i| k[i] != 1).collect();
            assert!(
                bad.is_empty(),
                "radius {r} tile {tile}: {} pixels not covered once, e.g. {:?}",
                bad.len(),
                &bad[..bad.len().min(5)]
            );
        }
    }
}

#[test]
fn grid_crossing_the_near_plane_is_watertight() {
    // A ground grid that runs under the camera (through the near plane) and far beyond the view.
    let mut b = SceneBuilder::new();
    let n = 24;
    let size = 400.0;
    let mut idx = vec![];
    for j in 0..=n {
        for i in 0..=n {
            let p = Vec3::new(
                (i as f32 / n as f32 - 0.5) * size,
                0.0,
                (j as f32 / n as f32 - 0.5) * size,
            );
            // Jitter interior vertices so edges are not axis aligned.
            let jit = if i % n != 0 && j % n != 0 {
                Vec3::new(
                    ((i * 7 + j * 13) % 5) as f32 * 0.37,
                    0.0,
                    ((i * 11 + j * 3) % 7) as f32 * 0.29,
                )
            } else {
                Vec3::ZERO
            };
            idx.push(b.vertex(p + jit, Some(Vec3::Y), None));
        }
    }
    for j in 0..n {
        for i in 0..n {
            let a = idx[j * (n + 1) + i];
            let bb = idx[j * (n + 1) + i + 1];
            let c = idx[(j + 1) * (n + 1) + i + 1];
            let d = idx[(j + 1) * (n + 1) + i];
            if (i + j) % 2 == 0 {
                b.triangle([a, bb, c], 0);
                b.triangle([a, c, d], 0);
            } else {
                b.triangle([a, bb, d], 0);
                b.triangle([bb, c, d], 0);
            }
        }
    }
    let s = b.build(Lights::scene_spec()).unwrap();
    // Camera 0.5 above the ground looking slightly down: the ground crosses the near plane.
    let c = cam(
        Vec3::new(3.0, 0.5, 2.0),
        Vec3::new(3.5, 0.2, -5.0),
        0.05,
        1000.0,
    );
    let (w, h) = (160, 120);
    let k = counts(&s, &c, w, h, 32);
    assert!(k.iter().all(|&v| v <= 1), "double hits");
    // Below the horizon every pixel is ground. The horizon's row: the far end of the grid is at
    // ~200 units, so rows a little below the middle are surely covered.
    for y in (h as usize * 3 / 5)..h as usize {
        for x in 0..w as usize {
            assert_eq!(k[y * w as usize + x], 1, "hole at {x},{y}");
        }
    }
    assert!(k[..w as usize].iter().all(|&v| v == 0), "sky is empty");
}

#[test]
fn nearest_fragment_wins_whatever_the_order() {
    let quad = |b: &mut SceneBuilder, z: f32, m: u32| {
        let v: Vec<u32> = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
            .iter()
            .map(|&(x, y)| b.vertex(Vec3::new(x, y, z), Some(Vec3::Z), None))
            .collect();
        b.triangle([v[0], v[1], v[2]], m);
        b.triangle([v[0], v[2], v[3]], m);
    };
    for near_first in [true, false] {
        let mut b = SceneBuilder::new();
        let red = b.material(Material::diffuse("red", Vec3::X));
        let green = b.material(Material::diffuse("green", Vec3::Y));
        if near_first {
            quad(&mut b, 0.5, red);
            quad(&mut b, 0.0, green);
        } else {
            quad(&mut b, 0.0, green);
            quad(&mut b, 0.5, red);
        }
        let s = b.build(support::unlit()).unwrap();
        let c = cam(Vec3::new(0.0, 0.0, 3.0), Vec3::ZERO, 0.1, 10.0);
        let fb = support::render(&s, &c, 64, 64, 2, 16);
        assert_eq!(
            fb.pixel(32, 32),
            [255, 0, 0, 255],
            "near_first={near_first}"
        );
    }
}

#[test]
fn nan_inf_and_degenerate_triangles_are_dropped() {
    let mut b = SceneBuilder::new();
    let p = |b: &mut SceneBuilder, x: f32, y: f32| b.vertex(Vec3::new(x, y, 0.0), None, None);
    let (a, bb, c) = (
        p(&mut b, -1.0, -1.0),
        p(&mut b, 1.0, -1.0),
        p(&mut b, 0.0, 1.0),
    );
    let nan = p(&mut b, f32::NAN, 0.0);
    let inf = p(&mut b, 0.0, f32::INFINITY);
    let huge = p(&mut b, 3.0e38, -3.0e38);
    b.triangle([a, bb, nan], 0);
    b.triangle([inf, bb, c], 0);
    b.triangle([a, a, c], 0);
    b.triangle([a, huge, c], 0);
    let mut s = b.build(Lights::scene_spec()).unwrap();
    s.triangles.push([0, 1, 99]); // out-of-range index
    if let tegula::Normals::PerTriangle(n) = &mut s.normals {
        n.push(Vec3::Z);
    }
    let cam = cam(Vec3::new(0.0, 0.0, 3.0), Vec3::ZERO, 0.1, 10.0);
    let mut r = Renderer::new(RenderOptions::default()).unwrap();
    let mut fb = tegula::Framebuffer::new(64, 64, true).unwrap();
    let st = r.render(&s, &cam, &mut fb).unwrap();
    assert_eq!(st.front.input, 5);
    assert_eq!(st.front.invalid, 1);
    assert_eq!(st.front.nonfinite, 2);
    assert_eq!(st.front.degenerate, 1);
    // The huge triangle is clipped to the guard band and drawn.
    assert!(fb
        .depth
        .as_ref()
        .unwrap()
        .iter()
        .all(|d| d.is_finite() && (0.0..=1.0).contains(d)));
    assert!(fb.color.iter().any(|p| p[0] > 0));
}

/// An occluder from x = -3 to `right` (3 fills the screen), a grid of `n × n` cells of two
/// triangles behind it and a quad that crosses it, in the order `occluder_first` says; unlit
/// materials red, green and blue.
fn hidden_grid(occluder_first: bool, right: f32, n: usize) -> Scene {
    let mut b = SceneBuilder::new();
    let red = b.material(Material::diffuse("red", Vec3::X));
    let green = b.material(Material::diffuse("green", Vec3::Y));
    let blue = b.material(Material::diffuse("blue", Vec3::Z));
    let quad = |b: &mut SceneBuilder, p: [Vec3; 4], m: u32| {
        let v: Vec<u32> = p
            .iter()
            .map(|&p| b.vertex(p, Some(Vec3::Z), None))
            .collect();
        b.triangle([v[0], v[1], v[2]], m);
        b.triangle([v[0], v[2], v[3]], m);
    };
    let occluder = |b: &mut SceneBuilder| {
        let c = |x: f32, y: f32| Vec3::new(x, y, 0.5);
        quad(
            b,
            [c(-3.0, -3.0), c(right, -3.0), c(right, 3.0), c(-3.0, 3.0)],
            red,
        );
    };
    if occluder_first {
        occluder(&mut b);
    }
    let step = 6.0 / n as f32;
    for j in 0..n {
        for i in 0..n {
            let (x, y) = (-3.0 + i as f32 * step, -3.0 + j as f32 * step);
            let c = |dx: f32, dy: f32| Vec3::new(x + dx, y + dy, -1.0);
            quad(
                &mut b,
                [c(0.0, 0.0), c(step, 0.0), c(step, step), c(0.0, step)],
                green,
            );
        }
    }
    if !occluder_first {
        occluder(&mut b);
    }
    // Tilted from z = 0 to z = 1: its near half pierces the occluder, so it must be drawn even
    // after the tiles have a depth bound.
    let c = |x: f32, y: f32, z: f32| Vec3::new(x, y, z);
    quad(
        &mut b,
        [
            c(-0.5, -0.5, 1.0),
            c(0.5, -0.5, 1.0),
            c(0.5, 0.5, 0.0),
            c(-0.5, 0.5, 0.0),
        ],
        blue,
    );
    b.build(support::unlit()).unwrap()
}

#[test]
fn triangles_behind_a_tiles_depth_bound_are_skipped_and_the_image_is_unchanged() {
    use tegula::DepthFormat;
    use tegula::Shading;
    let c = cam(Vec3::new(0.0, 0.0, 3.0), Vec3::ZERO, 0.1, 10.0);
    // Filling the screen (every tile gets a bound), and ending inside a tile, on the edge of
    // an 8 × 8 block (x = 56 px: only the covered blocks get a bound, and a triangle that
    // reaches from one into the next must still be drawn).
    // 40 × 40 cells of about 3 px: some reach across the edges of 8 × 8 blocks, and a 32 px
    // tile gets over 200 bin entries, so its bounds are refreshed after 64 of them and again;
    // 12 × 12 cells: 30–60 entries a tile, refreshed after 16 (`DepthBound::FIRST_FEW`).
    for (n, min_culled) in [(40, 500), (12, 50)] {
        for right in [3.0, 8.0 / 48.0 * 2.5 * 30f32.to_radians().tan() + 1e-4] {
            let (front, back) = (hidden_grid(true, right, n), hidden_grid(false, right, n));
            for depth in [DepthFormat::D32f, DepthFormat::D16, DepthFormat::D32fRev] {
                for shading in [Shading::Deferred, Shading::Forward] {
                    for threads in [1, 2] {
                        let o = RenderOptions {
                            threads,
                            tile_size: Some(32),
                            depth,
                            shading,
                            ..RenderOptions::default()
                        };
                        let what =
                            format!("n={n} right={right} {depth:?} {shading:?} threads={threads}");
                        let render = |s: &Scene| {
                            let mut r = Renderer::new(o.clone()).unwrap();
                            let mut fb = tegula::Framebuffer::new(96, 96, true).unwrap();
                            let stats = r.render(s, &c, &mut fb).unwrap();
                            (fb, stats.depth_culled)
                        };
                        let (a, culled) = render(&front);
                        let (b, _) = render(&back);
                        // Most of the grid comes after the occluder covers its tiles.
                        assert!(culled > min_culled, "{what}: {culled} culled");
                        assert_eq!(a.color, b.color, "{what}: colour");
                        assert_eq!(a.depth, b.depth, "{what}: depth");
                        assert_eq!(a.pixel(48, 48), [0, 0, 255, 255], "{what}: crossing quad");
                        assert_eq!(a.pixel(2, 2), [255, 0, 0, 255], "{what}: occluder");
                        if right < 1.0 {
                            assert_eq!(a.pixel(93, 2), [0, 255, 0, 255], "{what}: uncovered grid");
                        }
                    }
                }
            }
        }
    }
}
