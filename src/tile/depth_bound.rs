//! The tile's depth bound: per 8 × 8 block of the tile how far back its stored depth reaches,
//! so that a triangle behind every block it could touch is skipped before set-up
//! ([`Occlusion`]).

use crate::bins::grid::TileRect;
use crate::simd::F8;
use crate::simd::LANES;
use crate::tile::raster::TileRaster;

/// Blocks of the largest tile, 128 px (8 × 8 pixels each).
pub(crate) const MAX_BLOCKS: usize = (crate::limits::MAX_TILE_SIZE as usize / LANES).pow(2);

/// How far back a tile's depth buffer reaches, per 8 × 8 block and over the tile, refreshed
/// from the buffer after 64, 128, 256, ... bin entries (so the refreshes cost less than two
/// reads of the buffer per 64 entries): a triangle wholly at or behind the bound of every block
/// it could draw in cannot pass `LESS` there, and is skipped before set-up. Until a block is
/// covered its bound is the clear value, which hides nothing.
///
/// Unorm depth: every stored value is a whole number and every fragment is rounded, so a
/// fragment at `z >= zmin >= b` (with `b` whole) rounds to no less than `b`; the bounds are
/// rounded up to whole numbers to keep that true whatever the buffer holds.
pub struct DepthBound {
    /// The farthest of the blocks' bounds.
    far: f32,
    /// The nearest of the blocks' bounds: a triangle in front of it is visible somewhere, as
    /// far as blocks can tell.
    near: f32,
    blocks: [f32; MAX_BLOCKS],
    /// Blocks per row of `blocks`.
    per_row: usize,
    rect: TileRect,
    unorm: bool,
    /// Bin entries seen, and the count at which the next refresh falls.
    seen: u32,
    next: u32,
}

/// What a tile knows of its hidden surfaces, for `FrameTris::setup_before`: whether a
/// triangle whose nearest corner is at `zmin` lies wholly behind what the tile holds,
/// everywhere or in a pixel box.
pub(crate) trait Occlusion {
    /// Hidden everywhere in the tile.
    fn hides(&self, zmin: f32) -> bool;
    /// Hidden in the inclusive pixel box `bbox` (target pixels).
    fn hides_box(&self, zmin: f32, bbox: [i32; 4]) -> bool;
    /// A depth below which nothing is hidden: a triangle nearer than it needs neither test.
    fn near(&self) -> f32;
}

/// Knows nothing: every triangle is drawn (bin entries set up without a bound).
pub(crate) struct NothingHidden;

impl Occlusion for NothingHidden {
    #[inline(always)]
    fn hides(&self, _: f32) -> bool {
        false
    }
    #[inline(always)]
    fn hides_box(&self, _: f32, _: [i32; 4]) -> bool {
        false
    }
    #[inline(always)]
    fn near(&self) -> f32 {
        f32::INFINITY
    }
}

impl Occlusion for DepthBound {
    /// Whether nothing at or behind `zmin` can pass anywhere in the tile.
    #[inline(always)]
    fn hides(&self, zmin: f32) -> bool {
        zmin >= self.far
    }

    /// Whether nothing at or behind `zmin` can pass in the pixel box `bbox` (inclusive, target
    /// pixels). Only boxes within 2 × 2 blocks are looked up; larger ones are not hidden.
    #[inline(always)]
    fn hides_box(&self, zmin: f32, bbox: [i32; 4]) -> bool {
        if zmin < self.near {
            return false;
        }
        let at = |bx: i32, by: i32| {
            self.blocks
                .get(by as usize * self.per_row + bx as usize)
                .copied()
                .unwrap_or(f32::INFINITY)
        };
        let r = &self.rect;
        let x0 = (bbox[0] - r.x0).max(0);
        let y0 = (bbox[1] - r.y0).max(0);
        let (bx0, by0) = (x0 >> 3, y0 >> 3);
        // The box's first block alone decides most lookups (a visible triangle is in front of
        // it): the rest of the box only when it hides.
        if zmin < at(bx0, by0) {
            return false;
        }
        let x1 = (bbox[2] - r.x0).min(r.w - 1);
        let y1 = (bbox[3] - r.y0).min(r.h - 1);
        if x0 > x1 || y0 > y1 {
            return false;
        }
        let (bx1, by1) = (x1 >> 3, y1 >> 3);
        if bx1 - bx0 > 1 || by1 - by0 > 1 {
            return false;
        }
        zmin >= at(bx1, by0).max(at(bx0, by1)).max(at(bx1, by1))
    }

    /// The nearest of the blocks' farthest depths: `hides` and `hides_box` answer no below it.
    #[inline(always)]
    fn near(&self) -> f32 {
        self.near
    }
}

impl Default for DepthBound {
    fn default() -> DepthBound {
        DepthBound {
            far: f32::INFINITY,
            near: f32::INFINITY,
            blocks: [f32::INFINITY; MAX_BLOCKS],
            per_row: 0,
            rect: TileRect {
                x0: 0,
                y0: 0,
                w: 0,
                h: 0,
            },
            unorm: false,
            seen: 0,
            next: DepthBound::FIRST,
        }
    }
}

impl DepthBound {
    /// Bin entries before the first refresh of a tile of more than [`DepthBound::MANY`].
    pub const FIRST: u32 = 64;

    /// A tile of at most this many entries holds few triangles, mostly large ones, and is
    /// first refreshed after [`DepthBound::FIRST_FEW`]; its first ones may already cover
    /// whole blocks. A tile of more holds small ones, which cover little of it after a few:
    /// refreshed as early, it would pay for refreshes that hide nothing.
    pub const MANY: usize = 64;

    /// Bin entries before the first refresh of a tile of at most [`DepthBound::MANY`]: late
    /// enough for the first triangles to have covered blocks, early enough for the bound to hide
    /// the back faces drawn after the front ones (the SCENE_SPEC scene culls none). Of 4 to 64,
    /// 16 ran the fewest instructions on small scenes.
    pub const FIRST_FEW: u32 = 16;

    #[cfg(test)]
    /// The bound of a cleared tile (to `clear`, the depth format's clear value) on `rect`,
    /// first refreshed after [`DepthBound::FIRST`] entries.
    pub fn new(clear: f32, unorm: bool, rect: &TileRect) -> DepthBound {
        let mut b = DepthBound::default();
        b.reset(clear, unorm, rect, usize::MAX);
        b
    }

    /// Starts over for a cleared tile of `entries` bin entries, as [`DepthBound::new`]; the
    /// block array is not touched until the first refresh writes it (until then `near` is the
    /// clear value, so no lookup reads it).
    #[inline(always)]
    pub fn reset(&mut self, clear: f32, unorm: bool, rect: &TileRect, entries: usize) {
        self.far = clear;
        self.near = clear;
        self.rect = *rect;
        self.unorm = unorm;
        self.seen = 0;
        self.next = DepthBound::first_refresh(entries);
    }

    /// Entries before the first refresh of a tile of `entries`: a tile of no more than this
    /// is drawn without a bound.
    #[inline(always)]
    pub fn first_refresh(entries: usize) -> u32 {
        if entries <= DepthBound::MANY {
            DepthBound::FIRST_FEW
        } else {
            DepthBound::FIRST
        }
    }

    /// Bin entries until the next refresh (at least 1).
    #[inline(always)]
    pub fn left(&self) -> usize {
        (self.next - self.seen) as usize
    }

    /// Counts `n <= left()` more entries drawn into `raster`, refreshing the bounds from it
    /// when they reach the next refresh.
    #[inline(always)]
    pub(crate) fn advance<F: F8>(&mut self, n: usize, raster: &TileRaster) {
        self.seen += n as u32;
        if self.seen == self.next {
            self.next = self.next.saturating_mul(2);
            self.refresh::<F>(raster);
        }
    }

    /// Called outside the loop over bin entries (see `draw::draw_bins`), so that loop
    /// keeps its vector registers.
    #[inline(always)]
    fn refresh<F: F8>(&mut self, raster: &TileRaster) {
        let (w, h) = (self.rect.w.max(0) as usize, self.rect.h.max(0) as usize);
        self.per_row = raster.size / LANES;
        let n = (self.per_row * self.per_row).min(MAX_BLOCKS);
        raster.block_max_depth::<F>(w, h, &mut self.blocks[..n]);
        let (bw, bh) = (w.div_ceil(LANES), h.div_ceil(LANES));
        let (mut far, mut near) = (f32::NEG_INFINITY, f32::INFINITY);
        for row in self.blocks[..n].chunks_mut(self.per_row.max(1)).take(bh) {
            for b in &mut row[..bw] {
                if self.unorm {
                    *b = b.ceil();
                }
                far = far.max(*b);
                near = near.min(*b);
            }
        }
        self.far = far;
        self.near = near;
    }
}
