//! The stability sweeps: a parameter swept across the range where rasterizers are known to
//! fail, the error of tegula and of the naive float rasterizer (`naive.rs`) measured at each
//! step. Shared by `tests/all/sweeps.rs` (tegula stays at its floor) and `benches/sweeps.rs` (the
//! charts in the README).
#![allow(dead_code)]

use glam::{DVec3, Vec3};
use tegula::{
    Camera, DepthFormat, DirectionalLight, Encoding, Framebuffer, Lights, Material, RenderOptions,
    Renderer, Scene, SceneBuilder,
};

use super::naive;

/// Target size of every sweep (small: the naive rasterizer is slow and the sweeps many).
pub const W: u32 = 160;
/// See [`W`].
pub const H: u32 = 120;

fn opts() -> RenderOptions {
    RenderOptions {
        encoding: Encoding::Linear,
        background: [0, 0, 0, 0],
        threads: 2,
        ..RenderOptions::default()
    }
}

fn light() -> Lights {
    Lights {
        ambient: Vec3::splat(0.1),
        directional: vec![DirectionalLight {
            direction: Vec3::new(0.3, 0.8, 0.5).normalize(),
            color: Vec3::splat(0.9),
        }],
        points: vec![],
    }
}

/// The visible triangle per pixel as tegula's deferred pass sees it is not public; a frame's
/// colour and depth bytes are, and equal bytes mean equal pictures.
fn tegula_frame(s: &Scene, c: &Camera, o: RenderOptions) -> Framebuffer {
    let mut r = Renderer::new(o).expect("renderer");
    let mut fb = Framebuffer::new(W, H, true).expect("framebuffer");
    r.render(s, c, &mut fb).expect("render");
    fb
}

/// `model` moved by `offset` (rounded to f32 there, as a program placing it would store it),
/// and the same rounded model moved back to the origin exactly (f64 arithmetic), with cameras
/// that follow. Rendering both must give the same picture: every difference is the renderer's
/// loss of precision far from the origin.
fn moved(model: &Scene, cam: &Camera, d: f64) -> ((Scene, Camera), (Scene, Camera)) {
    // Three significant bits, so that d, 0.75·d and 0.375·d are all exact in f32.
    let e = 2f64.powi(d.log2().floor() as i32 - 2);
    let d = (d / e).round() * e;
    // f32-exact offsets, so a rounded position minus the offset is an f32 again.
    let o = DVec3::new(d, 0.75 * d, -0.375 * d);
    let far = |p: Vec3| (p.as_dvec3() + o).as_vec3();
    let back = |p: Vec3| (p.as_dvec3() - o).as_vec3();
    let mut at_d = model.clone();
    at_d.positions = model.positions.iter().map(|&p| far(p)).collect();
    at_d.update_bounds();
    let mut at_0 = model.clone();
    at_0.positions = at_d.positions.iter().map(|&p| back(p)).collect();
    at_0.update_bounds();
    let c_d = Camera {
        eye: far(cam.eye),
        target: far(cam.target),
        ..*cam
    };
    let c_0 = Camera {
        eye: back(c_d.eye),
        target: back(c_d.target),
        ..*cam
    };
    ((at_d, c_d), (at_0, c_0))
}

/// Fraction of pixels whose picture changes when the scene and camera move `d` units away from
/// the origin: `(tegula, naive)`. tegula compares colour and depth bytes, the naive rasterizer
/// its visible-triangle ids.
pub fn distance_error(model: &Scene, cam: &Camera, d: f64) -> (f64, f64) {
    let ((sd, cd), (s0, c0)) = moved(model, cam, d);
    let n = (W * H) as f64;
    let (a, b) = (
        tegula_frame(&sd, &cd, opts()),
        tegula_frame(&s0, &c0, opts()),
    );
    let (da, db) = (a.depth.unwrap(), b.depth.unwrap());
    let t = (0..a.color.len())
        .filter(|&i| a.color[i] != b.color[i] || da[i] != db[i])
        .count() as f64
        / n;
    let (na, nb) = (naive::render(&sd, &cd, W, H), naive::render(&s0, &c0, W, H));
    let v = na.ids.iter().zip(&nb.ids).filter(|(x, y)| x != y).count() as f64 / n;
    (t, v)
}

/// A fan of `n` slivers from apex `a` to the base `b → c` (pixel coordinates on a `W × H`
/// target), at z = 0 in front of a camera at distance 10: the slivers tile the triangle
/// `abc` exactly, with aspect ratios of about `n · |ab| / |bc|`.
pub fn sliver_fan(a: [f64; 2], b: [f64; 2], c: [f64; 2], n: usize) -> (Scene, Camera) {
    let cam = Camera {
        eye: Vec3::new(0.0, 0.0, 10.0),
        target: Vec3::ZERO,
        up: Vec3::Y,
        fov_y_deg: 40.0,
        near: 1.0,
        far: 100.0,
    };
    // Pixel (x, y) on the z = 0 plane: half-height 10·tan(20°) spans H/2 pixels.
    let s = 10.0 * (20f64).to_radians().tan() / (H as f64 / 2.0);
    let world = |p: [f64; 2]| {
        Vec3::new(
            ((p[0] - W as f64 / 2.0) * s) as f32,
            ((H as f64 / 2.0 - p[1]) * s) as f32,
            0.0,
        )
    };
    let mut bld = SceneBuilder::new();
    let m = bld.material(Material::diffuse("grey", Vec3::splat(0.7)));
    let apex = bld.vertex(world(a), Some(Vec3::Z), None);
    let base: Vec<u32> = (0..=n)
        .map(|i| {
            let t = i as f64 / n as f64;
            let p = [b[0] + (c[0] - b[0]) * t, b[1] + (c[1] - b[1]) * t];
            bld.vertex(world(p), Some(Vec3::Z), None)
        })
        .collect();
    for i in 0..n {
        bld.triangle([apex, base[i], base[i + 1]], m);
    }
    (bld.build(light()).expect("scene"), cam)
}

/// Whether pixel `(x, y)`'s centre lies inside triangle `abc` by more than `margin` pixels.
fn inside(a: [f64; 2], b: [f64; 2], c: [f64; 2], x: u32, y: u32, margin: f64) -> bool {
    let p = [x as f64 + 0.5, y as f64 + 0.5];
    let e = |u: [f64; 2], v: [f64; 2]| {
        let (dx, dy) = (v[0] - u[0], v[1] - u[1]);
        (
            (dx * (p[1] - u[1]) - dy * (p[0] - u[0])) / (dx * dx + dy * dy).sqrt(),
            0,
        )
    };
    let d = [e(a, b).0, e(b, c).0, e(c, a).0];
    d.iter().all(|&v| v > margin) || d.iter().all(|&v| v < -margin)
}

/// Holes and double hits among the pixel centres inside a fan of slivers of aspect ratio
/// `aspect` (several orientations): `(centres, tegula holes + doubles, naive holes + doubles)`.
pub fn sliver_errors(aspect: f64) -> (usize, usize, usize) {
    let (mut total, mut t_err, mut n_err) = (0, 0, 0);
    for k in 0..4 {
        // A long thin wedge: apex left, a short base right; rotated per k.
        let th = 0.3 + k as f64 * 0.7;
        let (cx, cy) = (W as f64 / 2.0, H as f64 / 2.0);
        let rot = |x: f64, y: f64| {
            [
                cx + x * th.cos() - y * th.sin(),
                cy + x * th.sin() + y * th.cos(),
            ]
        };
        let (len, base) = (70.0, 6.0);
        let (a, b, c) = (
            rot(-len / 2.0, 0.1),
            rot(len / 2.0, -base / 2.0),
            rot(len / 2.0, base / 2.0),
        );
        let n = ((aspect * base / len).round() as usize).max(1);
        let (s, cam) = sliver_fan(a, b, c, n);
        let mut r = Renderer::new(opts()).expect("renderer");
        let counts = r.coverage_counts(&s, &cam, W, H).expect("counts");
        let nv = naive::render(&s, &cam, W, H);
        for y in 0..H {
            for x in 0..W {
                if !inside(a, b, c, x, y, 0.02) {
                    continue;
                }
                let i = (y * W + x) as usize;
                total += 1;
                t_err += (counts[i] != 1) as usize;
                n_err += (nv.counts[i] != 1) as usize;
            }
        }
    }
    (total, t_err, n_err)
}

/// Two slanted surfaces a relative `1e-4` of their distance apart (≈ 100 units away, the
/// nearer drawn second), near plane at `far / ratio`: how many pixels do not show the nearer
/// one (z-fighting, or nothing at all where a format rounds both to the far plane). `format` `None` is the naive rasterizer (standard f32 depth from an f32
/// world-to-clip matrix).
pub fn zfight_pixels(ratio: f64, format: Option<DepthFormat>) -> usize {
    let far = 1000.0f64;
    let mut b = SceneBuilder::new();
    let (red, green) = super::red_and_green(&mut b);
    for (scale, m) in [(1.0, red), (1.0 - 1e-4, green)] {
        let v: Vec<u32> = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
            .iter()
            .map(|&(x, y): &(f64, f64)| {
                // Depth 80 to 120 across x: the two planes meet nowhere in view.
                let z = -(100.0 + 20.0 * x) * scale;
                let p = DVec3::new(x * 80.0 * scale, y * 60.0 * scale, z);
                b.vertex(p.as_vec3(), Some(Vec3::Z), None)
            })
            .collect();
        b.triangle([v[0], v[1], v[2]], m);
        b.triangle([v[0], v[2], v[3]], m);
    }
    let s = b.build(light()).expect("scene");
    let cam = Camera {
        eye: Vec3::ZERO,
        target: Vec3::new(0.0, 0.0, -1.0),
        up: Vec3::Y,
        fov_y_deg: 40.0,
        near: (far / ratio) as f32,
        far: far as f32,
    };
    match format {
        Some(f) => {
            let fb = tegula_frame(&s, &cam, RenderOptions { depth: f, ..opts() });
            fb.color.iter().filter(|p| p[1] == 0).count()
        }
        None => {
            let nv = naive::render(&s, &cam, W, H);
            nv.ids.iter().filter(|&&id| id < 2).count()
        }
    }
}

/// One camera position of the walk through a closed mesh across the near plane: `(tegula
/// pixels that disagree with the ray caster, tegula non-finite depth values, naive pixels that
/// disagree)`. Disagreeing: coverage differs, or the view depth differs by more than 1e-4 of
/// itself plus what vertex snapping explains (the surface's depth change over 8/256 pixel,
/// the partial mask's rule, estimated from the ray caster's neighbours), on a pixel that is not partial (sample near an
/// edge or a depth tie, see `Renderer::partial_mask`).
pub fn near_plane_step(s: &Scene, bvh: &tegula::Bvh, cam: &Camera) -> (usize, usize, usize) {
    let mut r = Renderer::new(opts()).expect("renderer");
    let fb = tegula_frame(s, cam, opts());
    let mut rt = Framebuffer::new(W, H, true).expect("framebuffer");
    r.raytrace(s, bvh, cam, &mut rt).expect("raytrace");
    let partial = r
        .partial_mask(s, cam, W, H, 1.0 / 256.0)
        .expect("partial mask");
    let depth = fb.depth.as_ref().unwrap();
    let nonfinite = depth.iter().filter(|d| !d.is_finite()).count();
    let nv = naive::render(s, cam, W, H);
    let rd = rt.depth.as_ref().unwrap();
    let view = |z: f32| DepthFormat::D32f.to_view_depth(z, cam.near, cam.far);
    let slope = |i: usize| {
        let (x, y) = ((i as u32 % W) as i64, (i as u32 / W) as i64);
        let w0 = view(rd[i]);
        [(-1, 0), (1, 0), (0, -1), (0, 1)]
            .iter()
            .filter_map(|&(dx, dy)| {
                let (u, v) = (x + dx, y + dy);
                (u >= 0 && v >= 0 && u < W as i64 && v < H as i64)
                    .then(|| (u + v * W as i64) as usize)
                    .filter(|&j| rd[j] < 1.0)
                    .map(|j| (view(rd[j]) - w0).abs())
            })
            .fold(0.0f64, f64::max)
    };
    let bad = |d: &[f32]| {
        (0..rd.len())
            .filter(|&i| {
                let (a, b) = (d[i] < 1.0, rd[i] < 1.0);
                if b && slope(i) > 0.1 * view(rd[i]) {
                    return false;
                }
                let tol = |w: f64| 1e-4 * w + slope(i) * 8.0 / 256.0;
                !partial[i]
                    && (a != b || (a && (view(d[i]) - view(rd[i])).abs() > tol(view(rd[i]))))
            })
            .count()
    };
    (bad(depth), nonfinite, bad(&nv.depth))
}

/// Position `t` (0 = outside, 1 = out the other side) of the walk through a model with bounds
/// `b`: eye moving along the walk, looking along it, near plane at 0.05 of the radius.
pub fn walk_camera(b: &tegula::Bounds, t: f32) -> Camera {
    let from = b.center() + Vec3::new(-1.5, 0.1, 0.2) * b.radius();
    let to = b.center() + Vec3::new(1.5, 0.1, -0.2) * b.radius();
    let eye = from.lerp(to, t);
    Camera {
        eye,
        target: eye + (to - from),
        up: Vec3::Y,
        fov_y_deg: 70.0,
        near: 0.05 * b.radius(),
        far: 10.0 * b.radius(),
    }
}
