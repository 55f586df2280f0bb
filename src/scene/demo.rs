//! The built-in demo scene, made in code so a fresh checkout can render something without any
//! model files: a textured ground plane, objects of different materials, coloured point lights.

use std::f32::consts::{PI, TAU};

use glam::{Vec2, Vec3};

use crate::camera::Camera;
use crate::scene::texture::Texture;
use crate::scene::{DirectionalLight, Lights, Material, PointLight, Scene, SceneBuilder};

/// Adds a UV sphere with smooth normals.
pub fn add_sphere(b: &mut SceneBuilder, c: Vec3, r: f32, slices: u32, stacks: u32, mat: u32) {
    let base = b.vertex_count() as u32;
    for j in 0..=stacks {
        let th = PI * j as f32 / stacks as f32;
        for i in 0..=slices {
            let ph = TAU * i as f32 / slices as f32;
            let n = Vec3::new(th.sin() * ph.cos(), th.cos(), -th.sin() * ph.sin());
            let uv = Vec2::new(i as f32 / slices as f32, 1.0 - j as f32 / stacks as f32);
            b.vertex(c + n * r, Some(n), Some(uv));
        }
    }
    let row = slices + 1;
    for j in 0..stacks {
        for i in 0..slices {
            let a = base + j * row + i;
            let (bb, cc, d) = (a + 1, a + row + 1, a + row);
            if j > 0 {
                b.triangle([a, d, bb], mat);
            }
            if j + 1 < stacks {
                b.triangle([bb, d, cc], mat);
            }
        }
    }
}

/// Adds an axis-aligned box with flat faces (each face has its own vertices and normal).
pub fn add_box(b: &mut SceneBuilder, c: Vec3, half: Vec3, mat: u32) {
    let axes = [Vec3::X, Vec3::Y, Vec3::Z];
    for (k, &n) in axes.iter().enumerate() {
        for s in [-1.0f32, 1.0] {
            let n = n * s;
            let u = axes[(k + 1) % 3] * s;
            let v = n.cross(u);
            let (hn, hu, hv) = (half[k], half[(k + 1) % 3], half[(k + 2) % 3]);
            let corner = |a: f32, bb: f32| c + n * hn + u * (a * hu) + v * (bb * hv);
            let ids = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)].map(|(x, y)| {
                b.vertex(
                    corner(x, y),
                    Some(n),
                    Some(Vec2::new(x * 0.5 + 0.5, y * 0.5 + 0.5)),
                )
            });
            b.triangle([ids[0], ids[1], ids[2]], mat);
            b.triangle([ids[0], ids[2], ids[3]], mat);
        }
    }
}

/// Adds a torus around the y axis.
pub fn add_torus(b: &mut SceneBuilder, c: Vec3, big: f32, small: f32, nu: u32, nv: u32, mat: u32) {
    let base = b.vertex_count() as u32;
    for j in 0..=nv {
        let v = TAU * j as f32 / nv as f32;
        for i in 0..=nu {
            let u = TAU * i as f32 / nu as f32;
            let ring = Vec3::new(u.cos(), 0.0, -u.sin());
            let n = ring * v.cos() + Vec3::Y * v.sin();
            b.vertex(
                c + ring * big + n * small,
                Some(n),
                Some(Vec2::new(i as f32 / nu as f32, j as f32 / nv as f32)),
            );
        }
    }
    let row = nu + 1;
    for j in 0..nv {
        for i in 0..nu {
            let a = base + j * row + i;
            b.triangle([a, a + 1, a + row + 1], mat);
            b.triangle([a, a + row + 1, a + row], mat);
        }
    }
}

/// A square in the xz plane facing +y, `repeat` texture repetitions across it.
pub fn add_ground(b: &mut SceneBuilder, c: Vec3, half: f32, repeat: f32, mat: u32) {
    let n = Some(Vec3::Y);
    let ids = [(-1.0f32, 1.0f32), (1.0, 1.0), (1.0, -1.0), (-1.0, -1.0)].map(|(x, z)| {
        b.vertex(
            c + Vec3::new(x * half, 0.0, z * half),
            n,
            Some(Vec2::new(
                (x * 0.5 + 0.5) * repeat,
                (0.5 - z * 0.5) * repeat,
            )),
        )
    });
    b.triangle([ids[0], ids[1], ids[2]], mat);
    b.triangle([ids[0], ids[2], ids[3]], mat);
}

/// A two-tone checkerboard texture (sRGB bytes); `size` is clamped to 1..=4096.
pub fn checker(size: u32, cells: u32, a: [u8; 3], b: [u8; 3]) -> Texture {
    let size = size.clamp(1, 4096);
    let cell = (size / cells.max(1)).max(1);
    let texels = (0..size * size)
        .map(|i| {
            let (x, y) = (i % size, i / size);
            let c = if ((x / cell) + (y / cell)) % 2 == 0 {
                a
            } else {
                b
            };
            [c[0], c[1], c[2], 255]
        })
        .collect();
    Texture::new(size, size, texels, "checker").expect("valid checker size")
}

/// The demo scene and its camera.
pub fn demo_scene() -> (Scene, Camera) {
    let mut b = SceneBuilder::new();
    let tex = b.texture(checker(256, 8, [200, 200, 195], [90, 92, 100]));
    let ground = b.material(Material {
        name: "ground".into(),
        diffuse: Vec3::splat(1.0),
        diffuse_map: Some(tex),
        ..Material::default()
    });
    let red = b.material(Material {
        name: "red plastic".into(),
        diffuse: Vec3::new(0.75, 0.08, 0.06),
        specular: Vec3::splat(0.5),
        shininess: 64.0,
        ..Material::default()
    });
    let blue = b.material(Material::diffuse("blue matte", Vec3::new(0.1, 0.25, 0.8)));
    let gold = b.material(Material {
        name: "gold".into(),
        diffuse: Vec3::new(0.5, 0.35, 0.08),
        specular: Vec3::new(0.9, 0.7, 0.3),
        shininess: 24.0,
        ..Material::default()
    });
    let white = b.material(Material {
        name: "white".into(),
        diffuse: Vec3::splat(0.85),
        specular: Vec3::splat(0.2),
        shininess: 16.0,
        ..Material::default()
    });
    add_ground(&mut b, Vec3::ZERO, 8.0, 8.0, ground);
    add_sphere(&mut b, Vec3::new(-1.6, 1.0, 0.0), 1.0, 96, 48, red);
    add_box(
        &mut b,
        Vec3::new(1.3, 0.75, -0.6),
        Vec3::new(0.75, 0.75, 0.75),
        blue,
    );
    add_torus(&mut b, Vec3::new(0.6, 0.35, 1.6), 0.8, 0.32, 96, 32, gold);
    add_sphere(&mut b, Vec3::new(3.2, 0.6, 1.2), 0.6, 64, 32, white);

    let lamp = |c: Vec3, p: Vec3| PointLight {
        position: p,
        color: c,
        intensity: 6.0,
        radius: PointLight::radius_for_cutoff(c, 6.0, 0.01),
    };
    let lights = Lights {
        ambient: Vec3::splat(0.06),
        directional: vec![DirectionalLight {
            direction: Vec3::new(-0.3, 1.0, 0.5).normalize(),
            color: Vec3::splat(0.35),
        }],
        points: vec![
            lamp(Vec3::new(1.0, 0.55, 0.25), Vec3::new(-0.2, 2.4, 2.2)),
            lamp(Vec3::new(0.3, 0.5, 1.0), Vec3::new(2.8, 1.8, -1.6)),
            lamp(Vec3::new(0.4, 1.0, 0.45), Vec3::new(-3.2, 1.2, -1.8)),
            lamp(Vec3::new(1.0, 0.3, 0.7), Vec3::new(3.6, 0.8, 2.8)),
        ],
    };
    let scene = b.build(lights).expect("the demo scene is valid");
    let camera = Camera {
        eye: Vec3::new(1.0, 3.4, 7.8),
        target: Vec3::new(0.6, 0.6, 0.2),
        up: Vec3::Y,
        fov_y_deg: 45.0,
        near: 0.1,
        far: 60.0,
    };
    (scene, camera)
}

/// A small deterministic pseudo-random generator (a 64-bit LCG): the same numbers on every
/// machine, for scattered lights, test scenes and benchmarks.
#[derive(Clone, Debug)]
pub struct Lcg(u64);

impl Lcg {
    /// A generator from a seed.
    pub fn new(seed: u64) -> Lcg {
        Lcg(seed)
    }
    /// The next value in [0, 1), 24 bits.
    pub fn next_f32(&mut self) -> f32 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 40) as f32 / (1u64 << 24) as f32
    }
    /// The next value in [0, 1), 53 bits.
    pub fn next_f64(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// `n` coloured point lights scattered uniformly over a box (a fixed seed gives the same lights
/// every time). Each has radius `radius` and an intensity that makes its inverse-square term
/// fall to 1/256 at that radius, divided among the lights so a pixel reached by many is not
/// blown out: `intensity = radius² / 256 · max(1, 16 / n)`.
pub fn scatter_lights(
    bounds: &crate::scene::Bounds,
    n: usize,
    radius: f32,
    seed: u64,
) -> Vec<PointLight> {
    let mut s = Lcg::new(seed ^ 0x9E37_79B9_7F4A_7C15);
    let mut rnd = || s.next_f32();
    let size = bounds.max - bounds.min;
    let intensity = radius * radius / 256.0 * (16.0 / n.max(1) as f32).max(1.0);
    (0..n)
        .map(|_| {
            let p = bounds.min + Vec3::new(rnd(), rnd(), rnd()) * size;
            // A saturated hue.
            let h = rnd() * 6.0;
            let c = |k: f32| (((h + k) % 6.0 - 3.0).abs() - 1.0).clamp(0.0, 1.0);
            PointLight {
                position: p,
                color: Vec3::new(c(0.0), c(4.0), c(2.0)),
                intensity,
                radius,
            }
        })
        .collect()
}
