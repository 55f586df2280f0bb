//! Resolve: the tile's linear colour encoded into the caller's target (and depth converted to
//! window depth), and for MSAA the per-sample-position colours summed and averaged first.

use crate::bins::grid::TileRect;
use crate::scene::texture::{encode_linear8, Encoding};
use crate::tile::shade::TileColor;
use crate::tile::window::TileTarget;
use crate::tile::worker::{TileCtx, TileWorker};

/// Adds one sample's colour to the sums: lit colour where something was drawn, the background
/// elsewhere; coverage counts drawn samples.
pub(crate) fn accumulate(
    sum: &mut TileColor,
    one: &TileColor,
    rect: &TileRect,
    size: usize,
    bg: [f32; 4],
) {
    let [sr, sg, sb, sa] = &mut sum.planes;
    let [r, g, b, a] = &one.planes;
    for y in 0..rect.h as usize {
        for i in y * size..y * size + rect.w as usize {
            let hit = a[i] > 0.0;
            sr[i] += if hit { r[i] } else { bg[0] };
            sg[i] += if hit { g[i] } else { bg[1] };
            sb[i] += if hit { b[i] } else { bg[2] };
            sa[i] += if hit { 1.0 } else { 0.0 };
        }
    }
}

/// The mean of `n` accumulated samples: colour, and coverage in `a`.
pub(crate) fn average(out: &mut TileColor, sum: &TileColor, rect: &TileRect, size: usize, n: u32) {
    let inv = 1.0 / n as f32;
    for (o, s) in out.planes.iter_mut().zip(&sum.planes) {
        for y in 0..rect.h as usize {
            for i in y * size..y * size + rect.w as usize {
                o[i] = s[i] * inv;
            }
        }
    }
}

/// Encodes the tile's colour into the target, and copies its depth (`depth`, else the raster's).
/// With `coverage_alpha`, `a` is a coverage fraction and alpha is blended with the
/// background's by it.
pub(crate) fn resolve(
    wk: &mut TileWorker,
    tt: &mut TileTarget<'_>,
    c: &TileCtx<'_>,
    depth: Option<&[f32]>,
    coverage_alpha: bool,
) {
    let size = c.grid.tile as usize;
    let bg = c.params.background;
    let enc = c.params.encoding;
    let [r, g, b, a] = &wk.color.planes;
    for (y, row) in tt.color.rows().enumerate() {
        let o = y * size;
        match enc {
            // 8 pixels at a time: the vector form of `Encoding::encode` (`encode_linear8`).
            Encoding::Linear => {
                let full = row.len() / 8 * 8;
                let (body, tail) = row.split_at_mut(full);
                for (k, px) in body.chunks_exact_mut(8).enumerate() {
                    let i = o + k * 8;
                    if let Ok(px) = <&mut [[u8; 4]; 8]>::try_from(px) {
                        *px = encode_linear8(
                            &r[i..i + 8],
                            &g[i..i + 8],
                            &b[i..i + 8],
                            &a[i..i + 8],
                            bg,
                        );
                    }
                }
                if !tail.is_empty() {
                    // The tile buffers are a multiple of 8 wide, so the last group is whole.
                    let i = o + full;
                    let v =
                        encode_linear8(&r[i..i + 8], &g[i..i + 8], &b[i..i + 8], &a[i..i + 8], bg);
                    for (px, v) in tail.iter_mut().zip(v) {
                        *px = v;
                    }
                }
            }
            enc => {
                for (x, px) in row.iter_mut().enumerate() {
                    let i = o + x;
                    *px = if a[i] > 0.0 {
                        [enc.encode(r[i]), enc.encode(g[i]), enc.encode(b[i]), 255]
                    } else {
                        bg
                    };
                }
            }
        }
    }
    if coverage_alpha && bg[3] != 255 {
        for (y, row) in tt.color.rows().enumerate() {
            for (x, px) in row.iter_mut().enumerate() {
                let cov = a[y * size + x].clamp(0.0, 1.0);
                if cov > 0.0 && cov < 1.0 {
                    px[3] = (cov * 255.0 + (1.0 - cov) * bg[3] as f32).round() as u8;
                }
            }
        }
    }
    resolve_depth(wk, tt, c, depth);
}

/// The depth part of [`resolve`]: the tile's depth (or `depth`, if given) into the target's
/// depth rows, if it has any.
pub(crate) fn resolve_depth(
    wk: &TileWorker,
    tt: &mut TileTarget<'_>,
    c: &TileCtx<'_>,
    depth: Option<&[f32]>,
) {
    let size = c.grid.tile as usize;
    if let Some(out) = tt.depth.as_mut() {
        let tile_depth: &[f32] = depth.unwrap_or(bytemuck::cast_slice(&wk.raster.depth));
        for (y, row) in out.rows().enumerate() {
            row.copy_from_slice(&tile_depth[y * size..y * size + row.len()]);
        }
    }
}
