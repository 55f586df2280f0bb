//! Handing out the caller's target tile by tile: [`TileQueue`] splits the target into disjoint
//! per-tile windows ([`TileTarget`](crate::tile::window::TileTarget)) and deals them to the
//! team's members in shares; a member that runs out takes from the others' shares, so no thread
//! waits while another holds several tiles.

use crate::bins::grid::TileGrid;
use crate::error::{invalid, Result};
use crate::target::Target;
use crate::tile::window::{window, TileTarget};

/// A target's per-tile windows, each handed out once, to whichever thread asks next: the tile
/// phase's threads take their tiles from one queue as they finish the last, with no list of
/// windows made up front. Each taker has a share of consecutive tiles, which it takes from the
/// front; a taker whose share is used up takes from the back of another's. So a thread's
/// tiles lie together, and a share whose thread is late or slow is still worked off. (Tiles
/// handed out from one shared counter, so that the two threads of a frame write neighbouring
/// tiles at once, are slower, likely because each thread's prefetchers then fetch lines of
/// the other's tiles.) Fails as [`split_target`] does.
pub struct TileQueue<'a, 'q> {
    color: std::ptr::NonNull<[u8; 4]>,
    depth: Option<std::ptr::NonNull<f32>>,
    grid: TileGrid,
    /// Per taker, the tiles of its share not handed out yet: `first | end << 32`.
    shares: &'q [Share],
    _borrow: std::marker::PhantomData<&'a mut [u8]>,
}

// SAFETY: the queue hands out each tile's windows at most once (a tile leaves its share's
// range, which only shrinks, in the one `fetch_update` that hands it out; the shares are
// disjoint and borrowed exclusively by this queue), so threads that share the queue hold
// disjoint pixels; the windows themselves are `Send` (see `TileWindow`).
unsafe impl Sync for TileQueue<'_, '_> {}
// SAFETY: as for `Sync`: moving the queue moves only the right to take windows.
unsafe impl Send for TileQueue<'_, '_> {}

impl<'a, 'q> TileQueue<'a, 'q> {
    /// The queue of `t`'s tiles on `grid`, for `shares.len()` takers (at least one), whose
    /// counters it keeps in `shares`.
    pub fn new(
        t: &'a mut Target<'_>,
        grid: &TileGrid,
        shares: &'q mut [Share],
    ) -> Result<TileQueue<'a, 'q>> {
        let Some(n) = (t.width as usize).checked_mul(t.height as usize) else {
            return Err(invalid!("target size {}x{} overflows", t.width, t.height));
        };
        // Rebuilt rather than trusted: the windows' bounds come from the grid's rects.
        if grid.tile == 0 || *grid != TileGrid::new(t.width, t.height, grid.tile) {
            return Err(invalid!(
                "tile grid {grid:?} does not divide a {}x{} target",
                t.width,
                t.height
            ));
        }
        if t.color.len() < n || t.depth.as_ref().is_some_and(|d| d.len() < n) {
            return Err(invalid!(
                "target buffers hold {} colour and {:?} depth pixels, {}x{} needs {n}",
                t.color.len(),
                t.depth.as_ref().map(|d| d.len()),
                t.width,
                t.height
            ));
        }
        let count = grid.count() as u64;
        if shares.is_empty() || count >= 1 << 32 {
            return Err(invalid!(
                "{count} tiles for {} takers: use 1 or more takers and fewer than 2^32 tiles",
                shares.len()
            ));
        }
        share_out(shares, count as usize);
        Ok(TileQueue {
            color: std::ptr::NonNull::from(&mut t.color[..]).cast(),
            depth: t
                .depth
                .as_deref_mut()
                .map(|d| std::ptr::NonNull::from(d).cast()),
            grid: *grid,
            shares,
            _borrow: std::marker::PhantomData,
        })
    }

    /// For taker `taker`, the windows of up to `n` tiles not handed out yet (at least one): the
    /// next ones of its share, or, once that is used up, the last ones of another's; `None`
    /// once every tile has been handed out.
    pub fn take(
        &self,
        taker: usize,
        n: usize,
    ) -> Option<impl Iterator<Item = TileTarget<'a>> + '_> {
        let tiles = take_share(self.shares, taker, n)?;
        let (color, depth, grid) = (self.color.as_ptr(), self.depth, &self.grid);
        Some(tiles.map(move |index| TileTarget {
            index,
            // SAFETY: both buffers hold `width * height` pixels and are borrowed mutably for
            // `'a` through the target; the grid was checked in `new`; `claim` took the indices
            // `tiles` out of their share for this call alone.
            color: unsafe { window(color, grid, index) },
            depth: depth.map(|d| unsafe { window(d.as_ptr(), grid, index) }),
        }))
    }
}

/// One taker's run of a [`TileQueue`] (or of another stage's items): the first index not taken
/// yet and one past its last, in 128 bytes of their own, so that takers updating their runs do
/// not contend for one cache line (and its prefetched neighbour). That matters with many
/// threads taking at once; at two it makes no measurable difference.
#[derive(Debug, Default)]
#[repr(align(128))]
pub struct Share(std::sync::atomic::AtomicU64);

/// Deals the indices `0 .. count` (below `2^32`) out to `shares.len()` takers: each share
/// (`first | end << 32`) a run of consecutive ones, in taker order.
pub(crate) fn share_out(shares: &mut [Share], count: usize) {
    let (m, count) = (shares.len().max(1) as u64, count as u64);
    for (k, s) in shares.iter_mut().enumerate() {
        let k = k as u64;
        *s.0.get_mut() = (k * count / m) | ((k + 1) * count / m) << 32;
    }
}

/// For taker `taker`, up to `n` indices not taken yet from shares dealt by [`share_out`]: the
/// next ones of its own share, or, once that is used up, the last ones of another's (so a
/// taker's indices lie together, and a late taker's share is still worked off); `None` once
/// every index has been taken. Each index is taken once.
pub(crate) fn take_share(
    shares: &[Share],
    taker: usize,
    n: usize,
) -> Option<std::ops::Range<usize>> {
    let m = shares.len();
    (0..m).find_map(|k| claim(&shares[(taker + k) % m].0, n as u64, k != 0, m > 1))
}

/// Takes up to `n` indices out of a share (`first | end << 32`), from its front or its back;
/// `None` if it is empty. With `others` (more than one taker), one at a time from the back,
/// and from the front once at most `2n` are left: the last pieces of a stage are then short,
/// and the takers finish together.
pub(crate) fn claim(
    share: &std::sync::atomic::AtomicU64,
    n: u64,
    back: bool,
    others: bool,
) -> Option<std::ops::Range<usize>> {
    use std::sync::atomic::Ordering::Relaxed;
    let mut got = None;
    let _ = share.fetch_update(Relaxed, Relaxed, |v| {
        let (lo, hi) = (v & 0xffff_ffff, v >> 32);
        if lo >= hi {
            got = None;
            return None;
        }
        let k = if others && (back || hi - lo <= 2 * n) {
            1
        } else {
            n.clamp(1, hi - lo)
        };
        if back {
            got = Some((hi - k, hi));
            Some(lo | (hi - k) << 32)
        } else {
            got = Some((lo, lo + k));
            Some((lo + k) | hi << 32)
        }
    });
    got.map(|(a, b)| a as usize..b as usize)
}

/// Splits a target into disjoint per-tile windows, in tile order. Fails when a buffer holds
/// fewer than `width * height` pixels (a `Target` built by hand rather than by
/// [`Target::new`]) or the grid is not the target's size.
pub fn split_target<'a>(t: &'a mut Target<'_>, grid: &TileGrid) -> Result<Vec<TileTarget<'a>>> {
    let mut one = [Share::default()];
    let q = TileQueue::new(t, grid, &mut one)?;
    // A lone taker gets its pieces whole: every tile in one take.
    Ok(q.take(0, grid.count()).into_iter().flatten().collect())
}
