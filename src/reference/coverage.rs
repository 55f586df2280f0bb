//! Exact coverage, for the tests: per pixel how many triangles of a set-up cover it
//! ([`count_coverage`]), and which pixels a triangle covers only in part ([`mark_partial`]),
//! from the same edge functions the rasterizer walks.

use wide::{f32x8, i32x8};

use crate::bins::grid::TileRect;
use crate::front::setup::{TriSetup, FLAG_UNORM_DEPTH};
use crate::simd::LANES;
use crate::tile::raster::{TileRaster, NO_TRIANGLE};
use crate::tile::walk::{clip_box, walk, ByClosure};

/// Adds 1 to `counts[y * size + x]` for every tile-local pixel the triangle covers (no depth
/// test): the additive-blending overdraw count of the conformance tests.
pub fn count_coverage(r: &TileRect, t: &TriSetup, size: usize, counts: &mut [u32]) {
    if size % LANES != 0 || r.w as usize > size || r.h as usize > size || counts.len() < size * size
    {
        return;
    }
    let Some(clipped) = clip_box(r, t) else {
        return;
    };
    let mut rows = ByClosure(|slot, _, _, cov: i32x8, _| {
        let base = slot * LANES;
        for (l, &c) in cov.to_array().iter().enumerate() {
            counts[base + l] += (c != 0) as u32;
        }
    });
    walk::<f32x8>(r, t, clipped, size / LANES, &mut rows);
}

/// Marks the tile-local pixels where triangle `t` (visibility id `id`) makes the result depend
/// on rounding, after the tile was rasterized into `raster`:
/// * its sample lies within `tol` sub-pixels of an edge of `t` (inside `t`, or outside by at
///   most `tol`) and `t` is not hidden behind the tile's final depth: dEQP's *partial* pixels,
///   whose coverage snapping may change;
/// * `t` covers the sample but lost the depth test to a surface less than the depth precision
///   away (32 ulp plus the plane's change over 8/256 px): a depth tie, which another exact
///   renderer may break the other way.
pub fn mark_partial(
    r: &TileRect,
    t: &TriSetup,
    id: u32,
    raster: &TileRaster,
    tol: f64,
    mask: &mut [bool],
) {
    let size = raster.size();
    if r.w as usize > size || r.h as usize > size || mask.len() < size * size {
        return;
    }
    let x0 = (t.bbox[0] - 1).max(r.x0);
    let y0 = (t.bbox[1] - 1).max(r.y0);
    let x1 = (t.bbox[2] + 1).min(r.x0 + r.w - 1);
    let y1 = (t.bbox[3] + 1).min(r.y0 + r.h - 1);
    // Exact edge values are sub-pixel distances times the edge length |(a, b)| in sub-pixels.
    let scale = [0, 1, 2].map(|k| {
        let len = ((t.a[k] as f64).powi(2) + (t.b[k] as f64).powi(2)).sqrt();
        if len > 0.0 {
            1.0 / len
        } else {
            0.0
        }
    });
    let slope = (t.z.dx.abs() + t.z.dy.abs()) * 8.0 / (1u32 << t.subpixel_bits()) as f32
        // A unorm format rounds to whole steps: values one step apart may tie.
        + if t.flags & FLAG_UNORM_DEPTH != 0 { 1.0 } else { 0.0 };
    for py in y0..=y1 {
        for px in x0..=x1 {
            let d = [0, 1, 2].map(|k| t.edge_exact(k, px, py) as f64 * scale[k]);
            if d.iter().any(|&v| v < -tol) {
                continue;
            }
            let (lx, ly) = ((px - r.x0) as usize, (py - r.y0) as usize);
            let (vis, final_z) = (raster.vis_at(lx, ly), raster.depth_at(lx, ly));
            let z = t.depth_at(px, py);
            let eps = 32.0 * (final_z.next_up() - final_z) + slope;
            let near_edge = d.iter().any(|&v| v.abs() <= tol);
            let hit = if near_edge {
                vis == NO_TRIANGLE || z <= final_z + eps
            } else {
                // Inside by more than the tolerance: a tie with the winner?
                vis != id && vis != NO_TRIANGLE && (z - final_z).abs() <= eps
            };
            if hit {
                mask[ly * size + lx] = true;
            }
        }
    }
}
