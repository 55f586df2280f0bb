//! The forward passes of a tile: [`Shading::Forward`](crate::Shading::Forward), where each
//! fragment that passes the depth test is shaded as it is drawn, and the transparent pass,
//! which blends the tile's transparent triangles back to front over the resolved opaque colour.

use crate::bins::chunk::{stored_id, STORED};
use crate::bins::grid::TileRect;
use crate::front::setup::TriSetup;
use crate::tile::draw::{draw_bins, DrawTri};
use crate::tile::gbuffer::attrs::{NormalPlanes, TriData};
use crate::tile::raster::TileRaster;
use crate::tile::shade::lights::TileLights;
use crate::tile::shade::{shade_sample, TileColor};
use crate::tile::worker::{TileCtx, TileWorker};

/// The forward path's opaque pass over a tile: every fragment that passes is shaded when it is
/// drawn. Out of line and in `wide`'s lanes, like the per-fragment shading (`draw_each`,
/// `shade_fragment`) it mostly runs: inlined beside the deferred path, it would make every
/// dispatched tile kernel much longer for a path that only
/// [`Shading::Forward`](crate::Shading::Forward) takes.
#[inline(never)]
pub(crate) fn forward_tile(wk: &mut TileWorker, c: &TileCtx<'_>, tile: usize, rect: &TileRect) {
    // Every binned light: the depth range is unknown until the tile is drawn.
    wk.lights.build(c.lights, tile, 0.0, f32::MAX, false);
    wk.color.clear();
    let size = wk.raster.size();
    let mut draw = DrawShaded {
        c,
        color: &mut wk.color,
        lights: &wk.lights,
        size,
    };
    draw_bins::<wide::f32x8>(&mut wk.raster, &mut wk.bound, c, tile, rect, &mut draw);
}

/// Forward shading: every fragment that passes is shaded into the tile's colour.
pub(crate) struct DrawShaded<'a, 'c> {
    c: &'a TileCtx<'c>,
    color: &'a mut TileColor,
    lights: &'a TileLights,
    size: usize,
}

impl DrawTri for DrawShaded<'_, '_> {
    #[inline(always)]
    fn draw(&mut self, raster: &mut TileRaster, rect: &TileRect, t: &TriSetup, _: usize, id: u32) {
        let c = self.c;
        let Some(attr) = c.tris.attr(id) else {
            return;
        };
        let (data, np) = TriData::with_planes(c.scene, c.layout, &attr);
        let (color, lights, size) = (&mut *self.color, self.lights, self.size);
        raster.draw_each(rect, t, id, c.tris, |x, y| {
            color.set(
                y * size + x,
                shade_fragment(c, lights, &attr, &data, &np, rect, x, y),
            );
        });
    }
}

/// Forward shading of one fragment of a set-up triangle at tile-local `(x, y)`.
#[inline]
#[allow(clippy::too_many_arguments)]
pub(crate) fn shade_fragment(
    c: &TileCtx<'_>,
    lights: &TileLights,
    attr: &crate::front::setup::TriAttr,
    data: &TriData<'_>,
    np: &NormalPlanes,
    rect: &TileRect,
    x: usize,
    y: usize,
) -> [f32; 4] {
    let (px, py) = (rect.x0 + x as i32, rect.y0 + y as i32);
    let s = data.sample_px(attr, np, px, py);
    let w = s.view_depth;
    let list = if c.layout.view_depth {
        lights.for_depth(w)
    } else {
        &[]
    };
    let col = shade_sample(
        c.scene,
        c.lights,
        list,
        &s,
        px as f32,
        py as f32,
        c.layout.view_depth,
    );
    [col.x, col.y, col.z, 1.0]
}

/// The forward pass for transparent triangles: sorted back to front by their mean view depth
/// (ties in submission order), depth-tested against the opaque depth without writing it, shaded
/// per fragment and blended `α·src + (1 − α)·dst` in linear colour.
pub(crate) fn transparent_pass(wk: &mut TileWorker, c: &TileCtx<'_>, tile: usize, rect: &TileRect) {
    wk.transparent.clear();
    for (ci, chunk) in c.tris.chunks.iter().enumerate() {
        for &r in chunk.transparent_bin(tile) {
            let l = r & !STORED;
            wk.transparent
                .push((chunk.depth_keys[l as usize], ci as u32, l));
        }
    }
    if wk.transparent.is_empty() {
        return;
    }
    // Stable: equal keys keep submission order.
    wk.transparent.sort_by(|a, b| b.0.total_cmp(&a.0));
    // All binned lights: transparent surfaces lie anywhere in front of the opaque depth.
    wk.lights.build(c.lights, tile, 0.0, f32::MAX, false);
    let size = wk.raster.size();
    let bg = c.params.background.map(|b| c.params.encoding.decode(b));
    for &(_, ci, l) in &wk.transparent {
        let Some((tri, attr)) = c.tris.stored(ci as usize, l) else {
            continue;
        };
        let attr = &attr;
        let opacity = c.scene.materials[c.scene.material_of(attr.src as usize) as usize].opacity;
        let id = stored_id(ci as usize, l);
        let (data, np) = TriData::with_planes(c.scene, c.layout, attr);
        let (color, lights) = (&mut wk.color, &wk.lights);
        wk.raster.test_each(rect, &tri, id, c.tris, |x, y, _| {
            let src = shade_fragment(c, lights, attr, &data, &np, rect, x, y);
            let i = y * size + x;
            let dst = color.get(i);
            let under = if dst[3] > 0.0 {
                [dst[0], dst[1], dst[2]]
            } else {
                [bg[0], bg[1], bg[2]]
            };
            let mut out = [0.0, 0.0, 0.0, 1.0];
            for k in 0..3 {
                out[k] = opacity * src[k] + (1.0 - opacity) * under[k];
            }
            color.set(i, out);
        });
    }
}
