//! The tile phase, the consumer of the bins: each tile is rasterized, shaded and resolved by one
//! worker with tile-local buffers (no atomics, no locks), in the lanes of the build the CPU has
//! ([`crate::simd::dispatch!`]).
//!
//! Per tile: an empty tile is filled with the background; otherwise, per sample position, the
//! bins are drawn into the depth and visibility buffers ([`draw`], [`raster`]), the g-buffer is
//! filled for the visible triangles ([`gbuffer`]) and shaded ([`shade`]), or the forward pass
//! runs ([`forward`]); transparent triangles are blended in order; [`resolve`] writes the
//! caller's target.

pub(crate) mod depth_bound;
pub(crate) mod draw;
pub(crate) mod fetch;
pub(crate) mod forward;
pub(crate) mod gbuffer;
pub(crate) mod raster;
pub(crate) mod resolve;
pub(crate) mod shade;
pub(crate) mod walk;
pub(crate) mod window;
pub(crate) mod worker;

use std::time::Instant;

use crate::bins::grid::TileRect;
use crate::options::Shading;
use crate::simd::F8;
use crate::tile::draw::{draw_bins, DrawDepth};
use crate::tile::forward::{forward_tile, transparent_pass};
use crate::tile::resolve::{accumulate, average, resolve_depth};
use crate::tile::shade::flat::{flat_values_to_target, shade_tile_to_target, OneLight};
use crate::tile::shade::{shade_tile, tile_depth_range};
use crate::tile::window::{TileTarget, TileWindow};
use crate::tile::worker::{TileCtx, TileWorker};

crate::simd::dispatch! {
    /// The tile phase of one tile: per sample position the opaque pass (deferred or forward)
    /// and the transparent pass, then the resolve. The whole tile phase is inlined into each
    /// tier's entry point, so all of it is compiled for that tier.
    pub(crate) fn run_tile(wk: &mut TileWorker, tt: TileTarget<'_>, c: &TileCtx<'_>)
        = run_tile_v, level: c.level;
}

/// [`run_tile`] in the lanes `F`.
#[inline(always)]
pub(crate) fn run_tile_v<F: F8>(wk: &mut TileWorker, mut tt: TileTarget<'_>, c: &TileCtx<'_>) {
    let tile = tt.index;
    let rect = c.grid.rect(tile);
    // Nothing binned here: the background, written straight to the target.
    if c.tris
        .chunks
        .iter()
        .all(|ch| ch.bin(tile).is_empty() && ch.transparent_bin(tile).is_empty())
    {
        tt.color.fill(c.params.background);
        if let Some(depth) = tt.depth.as_mut() {
            depth.fill(c.far);
        }
        return;
    }
    if c.shifts.len() == 1 {
        if draw_tile::<F>(wk, c, tile, &rect, Some(&mut tt.color)) {
            resolve_depth(wk, &mut tt, c, None);
        } else {
            resolve::resolve(wk, &mut tt, c, None, false);
        }
        return;
    }
    let size = c.grid.tile as usize;
    let bg = c.params.background.map(|b| c.params.encoding.decode(b));
    wk.prepare_accum(size);
    for &shift in c.shifts {
        let tris = c.tris.with_shift(shift);
        let cs = c.with_tris(&tris);
        draw_tile::<F>(wk, &cs, tile, &rect, None);
        accumulate(&mut wk.accum, &wk.color, &rect, size, bg);
        let depth: &[f32] = bytemuck::cast_slice(&wk.raster.depth);
        for ((s, n), &d) in wk.depth_sum.iter_mut().zip(&mut wk.depth_n).zip(depth) {
            // The clear value never passes LESS, so any other value was drawn. Added as 0 or
            // 1 with no branch: a conditional store becomes `vmaskmovps` (see `simd::avx2`).
            let drawn = d != c.far;
            *s += if drawn { d } else { 0.0 };
            *n += f32::from(u8::from(drawn));
        }
    }
    average(&mut wk.color, &wk.accum, &rect, size, c.shifts.len() as u32);
    let mut depth = std::mem::take(&mut wk.depth_sum);
    for (s, &n) in depth.iter_mut().zip(&wk.depth_n) {
        *s = if n > 0.0 { *s / n } else { c.far };
    }
    resolve::resolve(wk, &mut tt, c, Some(&depth), true);
    wk.depth_sum = depth;
}

/// One sample position's opaque and transparent passes over a tile, into `wk.color`; or, given
/// the tile's target rows and where the tile allows it (deferred, nothing transparent, lit by
/// the 8-wide directional shader), shaded and encoded straight into them, returning true.
#[inline(always)]
pub(crate) fn draw_tile<F: F8>(
    wk: &mut TileWorker,
    c: &TileCtx<'_>,
    tile: usize,
    rect: &TileRect,
    target: Option<&mut TileWindow<'_, [u8; 4]>>,
) -> bool {
    let rect = *rect;
    let transparent = c
        .tris
        .chunks
        .iter()
        .any(|ch| !ch.transparent_bin(tile).is_empty());
    match c.shading {
        Shading::Deferred => {
            let mut target = target.filter(|_| !transparent);
            if let (Some(rows), Some(colors)) = (target.as_deref_mut(), c.flat) {
                // One colour per triangle: the rasterizer writes the colours themselves, so no
                // g-buffer and no per-pixel shading.
                wk.raster.clear_values(c.far, colors.background());
                let mut draw = DrawDepth::<F> {
                    tris: c.tris,
                    colors: Some(colors),
                    lanes: std::marker::PhantomData,
                };
                draw_bins::<F>(&mut wk.raster, &mut wk.bound, c, tile, &rect, &mut draw);
                flat_values_to_target(&rect, &wk.raster, rows);
                return true;
            }
            wk.raster.clear_to(c.far);
            let mut draw = DrawDepth::<F> {
                tris: c.tris,
                colors: None,
                lanes: std::marker::PhantomData,
            };
            let drawn = draw_bins::<F>(&mut wk.raster, &mut wk.bound, c, tile, &rect, &mut draw);
            if let Some(rows) = target.as_deref_mut().filter(|_| c.fuse) {
                // The normal is the shader's only input: shaded as it is interpolated, with
                // no g-buffer in between.
                if let Some(one) = OneLight::<F>::of(&c.params, c.layout) {
                    let cache = &mut wk.normals;
                    cache.batch_for(drawn, &rect);
                    one.fill_and_shade(c.layout, &rect, &wk.raster, c.tris, c.scene, cache, rows);
                    return true;
                }
            }
            wk.gbuf
                .fill_v::<F>(c.layout, &rect, &wk.raster, c.tris, c.scene);
            c.counters.gbuffer_bytes.fetch_max(
                c.layout.bytes_per_pixel(),
                std::sync::atomic::Ordering::Relaxed,
            );
            if deferred_shade::<F>(wk, c, tile, target) {
                return true;
            }
        }
        Shading::Forward => {
            wk.raster.clear_to(c.far);
            forward_tile(wk, c, tile, &rect)
        }
    }
    if transparent {
        let t = Instant::now();
        transparent_pass(wk, c, tile, &rect);
        c.counters.transparent_ns.fetch_add(
            t.elapsed().as_nanos() as u64,
            std::sync::atomic::Ordering::Relaxed,
        );
    }
    false
}

/// Deferred shading of a tile whose raster buffers and g-buffer are filled, into `wk.color`;
/// or, given the tile's target rows, encoded straight into them where [`shade_tile_to_target`]
/// can. True if the colour went to the target.
#[inline(always)]
pub(crate) fn deferred_shade<F: F8>(
    wk: &mut TileWorker,
    c: &TileCtx<'_>,
    tile: usize,
    target: Option<&mut TileWindow<'_, [u8; 4]>>,
) -> bool {
    let rect = c.grid.rect(tile);
    let size = c.grid.tile as usize;
    let (lo, hi) = if c.layout.view_depth && c.lights.has_points() {
        tile_depth_range(&rect, &wk.raster, &wk.gbuf, size)
    } else {
        (1.0, 0.0)
    };
    wk.lights.build(c.lights, tile, lo, hi, c.cluster);
    if let Some(rows) = target {
        if shade_tile_to_target::<F>(
            &c.params, &wk.lights, &rect, &wk.raster, &wk.gbuf, size, rows,
        ) {
            return true;
        }
    }
    shade_tile(
        &c.params,
        c.lights,
        &wk.lights,
        &rect,
        &wk.raster,
        &wk.gbuf,
        size,
        &mut wk.color,
    );
    false
}
