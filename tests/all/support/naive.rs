//! A deliberately naive float rasterizer, the baseline of the stability sweeps (never part of
//! tegula): the world-to-clip matrix in f32, float edge functions at pixel centres, no
//! snapping, no fill rule (a centre on an edge is inside both neighbours), no geometric
//! clipping (a triangle with a corner at or behind the eye plane is dropped), f32 window depth
//! `z/w` interpolated linearly, depth test LESS. This is how euc and most tutorial rasterizers
//! work.

use glam::{Mat4, Vec3, Vec4};
use tegula::{Camera, Scene};

/// What the naive rasterizer produced.
pub struct NaiveFrame {
    /// Row-major visible triangle index per pixel, `u32::MAX` for none.
    pub ids: Vec<u32>,
    /// Window depth per pixel (1.0 where nothing was drawn).
    pub depth: Vec<f32>,
    /// How many triangles cover each pixel centre (no depth test).
    pub counts: Vec<u32>,
}

/// Renders `scene` through `camera` at `w × h`.
pub fn render(scene: &Scene, camera: &Camera, w: u32, h: u32) -> NaiveFrame {
    let m: Mat4 = camera.projection(w as f32 / h as f32) * camera.view();
    let n = (w * h) as usize;
    let mut f = NaiveFrame {
        ids: vec![u32::MAX; n],
        depth: vec![1.0; n],
        counts: vec![0; n],
    };
    let screen: Vec<Option<Vec3>> = scene
        .positions
        .iter()
        .map(|p| {
            let c: Vec4 = m * p.extend(1.0);
            if c.w <= 0.0 || !c.is_finite() {
                return None;
            }
            let ndc = c.truncate() / c.w;
            Some(Vec3::new(
                (ndc.x * 0.5 + 0.5) * w as f32,
                (0.5 - ndc.y * 0.5) * h as f32,
                ndc.z * 0.5 + 0.5,
            ))
        })
        .collect();
    for (id, t) in scene.triangles.iter().enumerate() {
        let (Some(a), Some(b), Some(c)) = (
            screen[t[0] as usize],
            screen[t[1] as usize],
            screen[t[2] as usize],
        ) else {
            continue;
        };
        let edge =
            |p: Vec3, q: Vec3, x: f32, y: f32| (q.x - p.x) * (y - p.y) - (q.y - p.y) * (x - p.x);
        let area = edge(a, b, c.x, c.y);
        if area == 0.0 || !area.is_finite() {
            continue;
        }
        let x0 = a.x.min(b.x).min(c.x).floor().max(0.0) as u32;
        let x1 = (a.x.max(b.x).max(c.x).ceil() as i64).clamp(0, w as i64) as u32;
        let y0 = a.y.min(b.y).min(c.y).floor().max(0.0) as u32;
        let y1 = (a.y.max(b.y).max(c.y).ceil() as i64).clamp(0, h as i64) as u32;
        for y in y0..y1 {
            for x in x0..x1 {
                let (px, py) = (x as f32 + 0.5, y as f32 + 0.5);
                let (e0, e1, e2) = (edge(b, c, px, py), edge(c, a, px, py), edge(a, b, px, py));
                let inside = if area > 0.0 {
                    e0 >= 0.0 && e1 >= 0.0 && e2 >= 0.0
                } else {
                    e0 <= 0.0 && e1 <= 0.0 && e2 <= 0.0
                };
                if !inside {
                    continue;
                }
                let i = (y * w + x) as usize;
                f.counts[i] += 1;
                let z = (e0 * a.z + e1 * b.z + e2 * c.z) / area;
                if z < f.depth[i] {
                    f.depth[i] = z;
                    f.ids[i] = id as u32;
                }
            }
        }
    }
    f
}
