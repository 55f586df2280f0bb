//! Exact oracles for the fuzz targets, shared with the tests.
//!
//! Each `check_*` function decodes arbitrary bytes into an input for one stage, runs the stage,
//! and compares the result with an independent statement of what the stage must do. A check
//! returns `Err` with a description when the stage is wrong; it never panics on its own. The
//! fuzz targets in `fuzz/` panic on `Err`, and `tests/all/fuzz_corpus.rs` replays the committed
//! corpora through the same functions on stable Rust.

use std::sync::{Mutex, OnceLock};

use glam::{DVec4, Vec3};

use crate::bins::grid::TileGrid;
use crate::camera::Camera;
use crate::front::clip::{clip_triangle, Polygon};
use crate::front::setup::{setup_triangle, Rejected, SetupVertex};
use crate::front::viewport::{ScreenVertex, Viewport};
use crate::limits::{GUARD_BAND_PX, MAX_CLIPPED_VERTICES, SUBPIXEL_ONE};
/// Internals the integration tests measure directly: the g-buffer layout a scene gets and the
/// sRGB decode table.
pub use crate::scene::texture::srgb_to_linear_table;
use crate::scene::{Lights, PointLight, SceneBuilder};
use crate::simd::Simd;
pub use crate::tile::gbuffer::layout::GBufferLayout;
use crate::tile::raster::TileRaster;
use crate::tile::walk::NoAlphaTest;
use crate::{Framebuffer, RenderOptions, Renderer};

/// Reads bytes as a stream of values; past the end it yields zeros.
pub struct Bytes<'a> {
    data: &'a [u8],
    pos: usize,
}

impl<'a> Bytes<'a> {
    /// Wraps the fuzzer's input.
    pub fn new(data: &'a [u8]) -> Bytes<'a> {
        Bytes { data, pos: 0 }
    }
    /// Next byte.
    pub fn u8(&mut self) -> u8 {
        let b = self.data.get(self.pos).copied().unwrap_or(0);
        self.pos += 1;
        b
    }
    /// Next little-endian u32.
    pub fn u32(&mut self) -> u32 {
        u32::from_le_bytes([self.u8(), self.u8(), self.u8(), self.u8()])
    }
    /// A float that is often special: raw bits (NaN, ±Inf, subnormals), small integers,
    /// huge or tiny magnitudes, or a plain value in [-4, 4].
    pub fn f32(&mut self) -> f32 {
        let mode = self.u8();
        let bits = self.u32();
        match mode % 8 {
            0 => f32::from_bits(bits),
            1 => (bits as i32 % 9) as f32,
            2 => (bits as f32 / u32::MAX as f32 - 0.5) * 2e38,
            3 => (bits as f32 / u32::MAX as f32 - 0.5) * 1e-30,
            4 => [
                0.0,
                -0.0,
                f32::INFINITY,
                f32::NEG_INFINITY,
                f32::NAN,
                f32::MAX,
                f32::MIN,
                f32::MIN_POSITIVE,
            ][(bits % 8) as usize],
            _ => (bits as f32 / u32::MAX as f32 - 0.5) * 8.0,
        }
    }
}

/// Outside of the clip volume widened by the guard band, beyond rounding at the input's scale
/// (plane distances weigh `w` by the guard-band factor, so rounding grows with it).
fn outside(c: DVec4, vp: &Viewport, scale: f64) -> bool {
    let tol = 1e-12 * scale * (1.0 + vp.gx.max(vp.gy) as f64);
    c.z < -c.w - tol
        || c.z > c.w + tol
        || c.x.abs() > vp.gx as f64 * c.w + tol
        || c.y.abs() > vp.gy as f64 * c.w + tol
}

/// Clipping: any clip-space triangle (NaN, ±Inf, huge, tiny, w <= 0, exactly on a plane).
/// Checks: output inside the clip volume widened by the guard band, at most the documented
/// number of vertices, unchanged corners bit for bit (and only corners that are inside every
/// plane), and the same cut points on a shared edge from both sides.
pub fn check_clip(data: &[u8]) -> Result<(), String> {
    let mut b = Bytes::new(data);
    let w = 1 + (b.u8() as u32 % 200);
    let h = 1 + (b.u8() as u32 % 200);
    let vp = Viewport::new(w, h);
    let mut v = [DVec4::ZERO; 4];
    for c in v.iter_mut() {
        *c = DVec4::new(
            b.f32() as f64,
            b.f32() as f64,
            b.f32() as f64,
            b.f32() as f64,
        );
        // Sometimes put a coordinate exactly on a plane.
        match b.u8() % 8 {
            0 => c.z = -c.w,
            1 => c.z = c.w,
            2 => c.x = vp.gx as f64 * c.w,
            3 => c.y = -(vp.gy as f64) * c.w,
            _ => {}
        }
    }
    let scale = v.iter().map(|c| c.abs().max_element()).fold(0.0, f64::max);
    let (mut p, mut q) = (Polygon::default(), Polygon::default());
    let tri = [v[0], v[1], v[2]];
    let ok = clip_triangle(tri, &vp, &mut p);
    if ok == p.vertices().is_empty() {
        return Err("return value disagrees with the polygon".into());
    }
    if ok && !(3..=MAX_CLIPPED_VERTICES).contains(&p.vertices().len()) {
        return Err(format!(
            "{} vertices, bound {MAX_CLIPPED_VERTICES}",
            p.vertices().len()
        ));
    }
    for c in p.vertices() {
        if !c.pos.is_finite() || outside(c.pos, &vp, scale) {
            return Err(format!("vertex {c:?} outside the clip volume for {tri:?}"));
        }
        if let Some(i) = c.original {
            if c.pos.to_array().map(f64::to_bits) != tri[i as usize].to_array().map(f64::to_bits) {
                return Err(format!(
                    "corner {i} changed: {:?} -> {:?}",
                    tri[i as usize], c.pos
                ));
            }
            if vp.outcode64(c.pos) != 0 {
                return Err(format!("corner {i} kept although outside a plane"));
            }
        }
    }
    // Every corner inside all planes must survive (if anything survives at all).
    for (i, c) in tri.iter().enumerate() {
        if ok && vp.outcode64(*c) == 0 && !p.vertices().iter().any(|v| v.original == Some(i as u8))
        {
            return Err(format!("inside corner {i} lost"));
        }
    }
    // Shared edge v0-v1, seen from (v0, v1, v2) and from (v1, v0, v3). Checked for geometry of
    // ordinary scale (|coordinates| <= 1e15, edge ends with |w| >= 1e-6): with the eye point on
    // the edge or coordinates spanning 60 orders of magnitude, polygons degenerate to slivers
    // whose cut points land where rounding puts them, all of it at w ~ 0, far off-screen.
    let ordinary = v.iter().all(|c| c.abs().max_element() <= 1e15)
        && v[0].w.abs() >= 1e-6
        && v[1].w.abs() >= 1e-6;
    if ok && ordinary && clip_triangle([v[1], v[0], v[3]], &vp, &mut q) {
        let on_edge = |poly: &Polygon| {
            let mut pts: Vec<[u64; 4]> = poly
                .vertices()
                .iter()
                .filter(|c| c.bary.z == 0.0 && c.original.is_none() && c.pos.w > 0.0)
                .map(|c| c.pos.to_array().map(f64::to_bits))
                .collect();
            pts.sort_unstable();
            pts.dedup();
            pts
        };
        let (a, bb) = (on_edge(&p), on_edge(&q));
        // Both see the same part of the edge, so the cut points on it must be the same bits.
        // Points at w <= 0 (where the edge runs through the frustum's apex, the eye) are
        // excluded: set-up drops them, so they cannot open a crack.
        if !a.is_empty() && !bb.is_empty() && a != bb {
            return Err(format!("edge cut differs: {a:?} vs {bb:?}"));
        }
    }
    Ok(())
}

/// The independent coverage rule: a sample exactly on an edge counts as inside when moving it
/// by `(ε, ε²)` (right, and a far smaller step down) enters the triangle. For an edge that is
/// not horizontal the x step decides (left edges are in), for a horizontal one the y step (top
/// edges are in): D3D's top-left rule, derived as a symbolic perturbation, in i128.
pub fn oracle_covers(v: [(i32, i32); 3], sx: i64, sy: i64) -> bool {
    let area = {
        let (a, b, c) = (v[0], v[1], v[2]);
        (b.0 as i128 - a.0 as i128) * (c.1 as i128 - a.1 as i128)
            - (c.0 as i128 - a.0 as i128) * (b.1 as i128 - a.1 as i128)
    };
    if area == 0 {
        return false;
    }
    let sign = if area > 0 { 1 } else { -1 };
    (0..3).all(|k| {
        let (a, b) = (v[k], v[(k + 1) % 3]);
        let (dx, dy) = ((b.0 - a.0) as i128 * sign, (b.1 - a.1) as i128 * sign);
        let e = dx * (sy as i128 - a.1 as i128) - dy * (sx as i128 - a.0 as i128);
        if e != 0 {
            e > 0
        } else if dy != 0 {
            -dy > 0
        } else {
            dx > 0
        }
    })
}

/// Scan conversion: a fixed-point triangle anywhere in the guard band, on a small target with a
/// small tile. Checks: the SIMD tile rasterizer covers exactly the pixels [`oracle_covers`]
/// covers, and every written depth lies within the vertices' depth range.
pub fn check_raster(data: &[u8]) -> Result<(), String> {
    let mut b = Bytes::new(data);
    let w = 1 + (b.u8() as u32 % 70);
    let h = 1 + (b.u8() as u32 % 50);
    let tile = [8u32, 16, 24, 32][(b.u8() % 4) as usize];
    let vp = Viewport::new(w, h);
    let lim = GUARD_BAND_PX * SUBPIXEL_ONE;
    let mut pts = [(0i32, 0i32); 3];
    let mut sv = [SetupVertex::original(ScreenVertex::default(), 0); 3];
    for (i, pt) in pts.iter_mut().enumerate() {
        // Mostly near the target, sometimes anywhere in the guard band.
        let far = b.u8() % 4 == 0;
        let mut coord = |span: i32| {
            let r = b.u32() as i64;
            let range = if far {
                lim as i64
            } else {
                (span as i64 + 4) * SUBPIXEL_ONE as i64
            };
            (r % (2 * range + 1) - range) as i32
        };
        *pt = (coord(w as i32), coord(h as i32));
        // In [0, 1): a fragment at depth 1 loses the LESS test against the cleared far plane.
        let z = (b.u8() as f32) / 256.0;
        sv[i] = SetupVertex::original(
            ScreenVertex {
                x: pt.0,
                y: pt.1,
                z,
                inv_w: 1.0,
            },
            i,
        );
    }
    let grid = TileGrid::new(w, h, tile);
    let want =
        |px: i32, py: i32| oracle_covers(pts, vp.center_x(px) as i64, vp.center_y(py) as i64);
    let t = match setup_triangle(sv, &vp, false, 0, 0) {
        Ok((t, _)) => t,
        Err(Rejected::Degenerate) | Err(Rejected::NoSamples) => {
            for py in 0..h as i32 {
                for px in 0..w as i32 {
                    if want(px, py) {
                        return Err(format!(
                            "set-up rejected a triangle covering pixel {px},{py}: {pts:?}"
                        ));
                    }
                }
            }
            return Ok(());
        }
        Err(e) => return Err(format!("unexpected rejection {e:?}")),
    };
    let (zmin, zmax) = (t.zmin, t.zmax);
    let mut tr = TileRaster::new(tile as usize);
    for i in 0..grid.count() {
        let r = grid.rect(i);
        tr.clear();
        tr.draw(&r, &t, 7, &NoAlphaTest);
        for y in 0..r.h {
            for x in 0..r.w {
                let (px, py) = (r.x0 + x, r.y0 + y);
                let got = tr.vis_at(x as usize, y as usize) == 7;
                if got != want(px, py) {
                    return Err(format!(
                        "pixel {px},{py} of {w}x{h} (tile {tile}): raster {got}, oracle {}: {pts:?}",
                        !got
                    ));
                }
                let d = tr.depth_at(x as usize, y as usize);
                if got && !(d >= zmin && d <= zmax) {
                    return Err(format!("depth {d} outside [{zmin}, {zmax}] at {px},{py}"));
                }
            }
        }
    }
    Ok(())
}

/// The OBJ/MTL loader on arbitrary bytes: it may fail, but with an error, not a panic.
pub fn check_obj(data: &[u8]) -> Result<(), String> {
    let opts = crate::LoadOptions::default();
    let base = std::path::Path::new("/nonexistent-tegula-fuzz-dir");
    if let Ok(l) = crate::scene::obj::parse_obj(data, std::path::Path::new("fuzz.obj"), base, &opts)
    {
        l.scene
            .validate()
            .map_err(|e| format!("loader built an invalid scene: {e}"))?;
    }
    Ok(())
}

/// Renderers kept across fuzz iterations, keyed by (threads, tile size): building a thread pool
/// per input would dominate the fuzzer's time.
type RendererCache = Vec<((usize, u32, Simd), Mutex<Renderer>)>;

fn renderer(threads: usize, tile: u32, simd: Simd) -> &'static Mutex<Renderer> {
    static R: OnceLock<RendererCache> = OnceLock::new();
    let all = R.get_or_init(|| {
        let mut v = Vec::new();
        for th in [1, 2] {
            for t in [8, 16, 64] {
                for simd in Simd::ALL {
                    let r = Renderer::new(RenderOptions {
                        threads: th,
                        tile_size: Some(t),
                        simd,
                        ..RenderOptions::default()
                    })
                    .expect("fuzz renderer");
                    v.push(((th, t, simd), Mutex::new(r)));
                }
            }
        }
        v
    });
    &all.iter()
        .find(|(k, _)| *k == (threads, tile, simd))
        .expect("known renderer")
        .1
}

/// The whole pipeline on a small arbitrary scene (a few triangles, a camera, lights): no panic,
/// and the same bytes for 1 and 2 threads, for three tile sizes, and for the AVX2 and baseline
/// tile kernels (the run-time dispatch). Where the input's last byte ends in three set bits,
/// the scene is plain (one material, no point light): under the default linear encoding, the
/// case of the one-light shader's fused tiles. (A rare value, so that most inputs of the
/// committed corpus keep the scenes they were found with.)
pub fn check_render(data: &[u8]) -> Result<(), String> {
    let plain = data.last().is_some_and(|v| v & 7 == 7);
    let mut b = Bytes::new(data);
    let w = 1 + (b.u8() as u32 % 64);
    let h = 1 + (b.u8() as u32 % 64);
    let ntri = 1 + b.u8() as usize % 8;
    let shininess = b.f32().abs().min(1e4);
    let mut corners = Vec::new();
    for _ in 0..ntri * 3 {
        let p = Vec3::new(b.f32(), b.f32(), b.f32());
        let n = (b.u8() % 2 == 0).then(|| Vec3::new(b.f32(), b.f32(), b.f32()));
        corners.push((p, n));
    }
    // The triangles `copies` times over, in order: a copy lies exactly on its original, so it
    // never passes `LESS` and the image is that of one copy.
    let build = |copies: usize, lights: Lights| {
        let mut sb = SceneBuilder::new();
        let m1 = sb.material(crate::Material::default());
        let m2 = if plain {
            m1
        } else {
            sb.material(crate::Material {
                specular: Vec3::splat(0.5),
                shininess,
                ..crate::Material::default()
            })
        };
        let ids: Vec<u32> = corners
            .iter()
            .map(|&(p, n)| sb.vertex(p, n, None))
            .collect();
        for _ in 0..copies {
            for (t, c) in ids.chunks_exact(3).enumerate() {
                sb.triangle([c[0], c[1], c[2]], if t % 2 == 0 { m1 } else { m2 });
            }
        }
        sb.build(lights)
    };
    let mut lights = Lights::scene_spec();
    for _ in 0..b.u8() % 4 {
        lights.points.push(PointLight {
            position: Vec3::new(b.f32(), b.f32(), b.f32()),
            color: Vec3::new(b.f32(), b.f32(), b.f32()),
            intensity: b.f32(),
            radius: b.f32(),
        });
    }
    if plain {
        lights.points.clear();
    }
    let scene = build(1, lights.clone()).map_err(|e| format!("builder: {e}"))?;
    let camera = Camera {
        eye: Vec3::new(b.f32(), b.f32(), b.f32()),
        target: Vec3::new(b.f32(), b.f32(), b.f32()),
        up: Vec3::new(b.f32(), b.f32(), b.f32()),
        fov_y_deg: b.f32() * 30.0,
        near: b.f32(),
        far: b.f32() * 100.0,
    };
    let mut out: Vec<Framebuffer> = Vec::new();
    let configs = [
        (1, 8, Simd::Auto),
        (2, 8, Simd::Auto),
        (2, 16, Simd::Auto),
        (1, 64, Simd::Auto),
        (2, 16, Simd::Avx2),
        (2, 16, Simd::Baseline),
    ];
    for (th, tile, simd) in configs {
        let mut fb = Framebuffer::new(w, h, true).map_err(|e| e.to_string())?;
        let r = renderer(th, tile, simd)
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .render(&scene, &camera, &mut fb);
        match r {
            Ok(_) => out.push(fb),
            Err(crate::Error::InvalidParameter(_)) if out.is_empty() => return Ok(()),
            Err(e) => return Err(format!("threads {th} tile {tile} {simd:?}: {e}")),
        }
    }
    // Enough bin entries per 8 px tile for the depth bounds to refresh and cull the copies.
    if let Ok(copies) = build(9, lights) {
        let mut fb = Framebuffer::new(w, h, true).map_err(|e| e.to_string())?;
        renderer(1, 8, Simd::Auto)
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .render(&copies, &camera, &mut fb)
            .map_err(|e| format!("copies: {e}"))?;
        out.push(fb);
    }
    for fb in &out[1..] {
        if fb.color != out[0].color
            || fb
                .depth
                .as_ref()
                .map(|d| d.iter().map(|v| v.to_bits()).collect::<Vec<_>>())
                != out[0]
                    .depth
                    .as_ref()
                    .map(|d| d.iter().map(|v| v.to_bits()).collect::<Vec<_>>())
        {
            return Err(
                "output differs between thread counts / tile sizes / SIMD levels, or with \
                 the triangles drawn 9 times over"
                    .into(),
            );
        }
    }
    if let Some(d) = &out[0].depth {
        if let Some(bad) = d.iter().find(|v| !(0.0..=1.0).contains(*v)) {
            return Err(format!("depth {bad} outside [0, 1]"));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn oracle_agrees_with_the_top_left_rule_on_a_known_case() {
        // Right triangle with its left and top edges through pixel centres (sub-pixel units).
        let v = [(0, 0), (1024, 0), (0, 1024)];
        assert!(
            oracle_covers(v, 0, 0),
            "top-left corner: both edges are top/left"
        );
        assert!(oracle_covers(v, 0, 512), "on the left edge");
        assert!(oracle_covers(v, 512, 0), "on the top edge");
        assert!(
            !oracle_covers(v, 512, 512),
            "on the hypotenuse (right/bottom)"
        );
        assert!(!oracle_covers(v, 1024, 0), "the right vertex");
        // Same triangle wound the other way.
        assert!(oracle_covers([v[0], v[2], v[1]], 0, 512));
    }

    #[test]
    fn checks_pass_on_simple_inputs() {
        for seed in 0..200u32 {
            let data: Vec<u8> = (0..160)
                .map(|i| (seed.wrapping_mul(2654435761).wrapping_add(i * 40503) >> 7) as u8)
                .collect();
            check_clip(&data).unwrap();
            check_raster(&data).unwrap();
            check_obj(&data).unwrap();
        }
    }
}
