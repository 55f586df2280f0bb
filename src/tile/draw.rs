//! Drawing a tile's bins: the tile's triangles are fetched in submission order, chunk after
//! chunk, asked of the depth bound, set up (one at a time or eight at a time), and handed to a
//! [`DrawTri`], which rasterizes them into the tile's depth and visibility buffers.

use crate::bins::chunk::TriRef;
use crate::bins::grid::TileRect;
use crate::front::setup::TriSetup;
use crate::simd::F8;
use crate::simd::LANES;
use crate::tile::depth_bound::{DepthBound, NothingHidden, Occlusion};
use crate::tile::fetch::FrameTris;
use crate::tile::raster::TileRaster;
use crate::tile::shade::flat::FlatColors;
use crate::tile::worker::TileCtx;

/// Sets up every opaque bin entry of `tile`, chunk by chunk in submission order, and hands it
/// to `draw` with the tile's depth buffer, except the triangles that lie wholly behind the
/// [`DepthBound`] (counted in the context's `depth_culled`). Returns how many it handed to
/// `draw`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(crate) fn draw_bins<F: F8>(
    raster: &mut TileRaster,
    bound: &mut DepthBound,
    c: &TileCtx<'_>,
    tile: usize,
    rect: &TileRect,
    draw: &mut impl DrawTri,
) -> usize {
    let entries: usize = c.tris.chunks.iter().map(|ch| ch.bin(tile).len()).sum();
    if entries <= DepthBound::first_refresh(entries) as usize {
        // Too few entries for a refresh: no bound would hide anything.
        let mut culled = 0;
        for (ci, chunk) in c.tris.chunks.iter().enumerate() {
            let bin = chunk.bin(tile);
            culled +=
                draw_entries::<F>(raster, rect, c, ci, bin, 0..bin.len(), &NothingHidden, draw);
        }
        return entries - culled as usize;
    }
    bound.reset(
        c.far,
        c.tris.vp.depth.unorm_scale().is_some(),
        rect,
        entries,
    );
    let mut culled = 0u64;
    for (ci, chunk) in c.tris.chunks.iter().enumerate() {
        let bin = chunk.bin(tile);
        let mut k = 0;
        while k < bin.len() {
            // Up to the next refresh, a loop without the refresh in it: as an out-of-line call
            // there it would cost the loop its vector registers.
            let end = bin.len().min(k + bound.left());
            culled += draw_entries::<F>(raster, rect, c, ci, bin, k..end, bound, draw);
            bound.advance::<F>(end - k, raster);
            k = end;
        }
    }
    if culled > 0 {
        c.counters
            .depth_culled
            .fetch_add(culled, std::sync::atomic::Ordering::Relaxed);
    }
    entries - culled as usize
}

/// Fewest bin entries set up together ([`FrameTris::setup8`]); shorter runs are set up one by
/// one. Four is where the lanes start to pay in small scenes, whose tiles hold few entries
/// each: batches of two or three ran more instructions there, and a higher minimum leaves more
/// of their short runs to the scalar set-up.
pub(crate) const BATCH_MIN: usize = 4;

/// Sets up and draws entries `range` of chunk `ci`'s bin `bin`, in order, eight at a time where
/// there are at least [`BATCH_MIN`]; returns how many `bound` hid.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(crate) fn draw_entries<F: F8>(
    raster: &mut TileRaster,
    rect: &TileRect,
    c: &TileCtx<'_>,
    ci: usize,
    bin: &[TriRef],
    range: std::ops::Range<usize>,
    bound: &impl Occlusion,
    draw: &mut impl DrawTri,
) -> u64 {
    let mut culled = 0;
    let mut k = range.start;
    while k < range.end {
        let n = (range.end - k).min(LANES);
        let Some(refs) = bin.get(k..k + n) else {
            break;
        };
        // Later entries' triangles and corners, while these are drawn: a tile's triangles lie
        // scattered through the scene's arrays, and each would cost a cache miss.
        for &ahead in bin
            .get(k + PREFETCH_AHEAD..)
            .unwrap_or_default()
            .iter()
            .take(n)
        {
            c.tris.prefetch(ci, ahead);
        }
        // A loop per kind of set-up, each with its own `draw`: one loop choosing the set-up per
        // entry runs more instructions, with the batch built in place or not.
        if n >= BATCH_MIN {
            let batch = c.tris.setup8::<F>(refs, bound);
            for (l, &r) in refs.iter().enumerate() {
                match c.tris.setup_in(ci, &batch, l, r, bound) {
                    Some((t, id)) => draw.draw(raster, rect, &t, ci, id),
                    None => culled += 1,
                }
            }
        } else {
            for &r in refs {
                match c.tris.setup_before(ci, r, bound) {
                    Some((t, id)) => draw.draw(raster, rect, &t, ci, id),
                    None => culled += 1,
                }
            }
        }
        k += n;
    }
    culled
}

/// What [`draw_bins`] does with each triangle it sets up. A trait with an
/// `#[inline(always)]` method rather than a closure: a closure stays a call per triangle.
pub(crate) trait DrawTri {
    fn draw(
        &mut self,
        raster: &mut TileRaster,
        rect: &TileRect,
        t: &TriSetup,
        chunk: usize,
        id: u32,
    );
}

/// Deferred shading: depth and visibility only; with `colors`, each triangle's colour in
/// place of its id.
pub(crate) struct DrawDepth<'a, 'c, F> {
    pub(crate) tris: &'a FrameTris<'a>,
    pub(crate) colors: Option<FlatColors<'c>>,
    pub(crate) lanes: std::marker::PhantomData<F>,
}

impl<F: F8> DrawTri for DrawDepth<'_, '_, F> {
    #[inline(always)]
    fn draw(
        &mut self,
        raster: &mut TileRaster,
        rect: &TileRect,
        t: &TriSetup,
        chunk: usize,
        id: u32,
    ) {
        let value = match &self.colors {
            Some(c) => c.get::<F>(chunk, id, self.tris),
            None => id,
        };
        raster.draw_value_v::<F>(rect, t, id, value, self.tris);
    }
}

/// How many bin entries ahead of a group's first the tile loop starts prefetching, a group's
/// worth. Prefetching the entries right after the group instead (one to three ahead in the
/// short groups of a small scene) is slower on small scenes, likely because so close ahead the
/// loads are still in flight when those entries are set up.
pub(crate) const PREFETCH_AHEAD: usize = 4;
