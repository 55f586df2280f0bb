//! The thread team of a frame: the calling thread works beside the pool's threads in each
//! parallel stage (vertex batches, front-end chunks, tiles) instead of handing the frame to the
//! pool and waiting, so no stage starts or ends with a thread wake-up on the critical path.

use std::time::{Duration, Instant};

use crate::limits;

/// The threads of one frame's stages (vertices, front end, tiles): the calling thread
/// (member 0) and up to `threads − 1` of the pool's threads (members 1 ..). Each member takes
/// the stage's work from shared counters until none is left (`queue::take_share`), so a
/// helper that starts late only finds less to do, and the calling thread never waits for the
/// pool to start.
///
/// Why not `pool.install` and rayon's own joins: a pool thread that has gone to sleep is slow
/// to wake, above all on a VM, and each frame would have up to three such waits on its critical
/// path (the frame handed to the pool, the front end's join, the frame handed back), which a
/// small scene's short frame feels most (figures in `docs/architecture.md`).
pub(crate) struct Team<'p> {
    pool: &'p rayon::ThreadPool,
    helpers: usize,
}

/// How long the calling thread spins, at most, for helpers still inside their last piece of
/// work before it lets rayon's scope wait for them (which may sleep).
pub(crate) const TEAM_SPIN: Duration = Duration::from_micros(500);

impl<'p> Team<'p> {
    pub(crate) fn of(pool: &'p rayon::ThreadPool) -> Team<'p> {
        Team {
            pool,
            helpers: pool.current_num_threads().saturating_sub(1),
        }
    }

    /// Runs `work(member)` on the calling thread and on up to `max_helpers` pool threads, and
    /// returns when all have. `work` must take its share from a common source until it runs
    /// out, and must not itself run rayon work (a member is not always a pool thread).
    pub(crate) fn run(&self, max_helpers: usize, work: &(dyn Fn(usize) + Sync)) {
        use std::sync::atomic::{AtomicUsize, Ordering};
        let helpers = self.helpers.min(max_helpers);
        if helpers == 0 {
            work(0);
            return;
        }
        let started = AtomicUsize::new(0);
        let finished = AtomicUsize::new(0);
        self.pool.in_place_scope(|s| {
            for member in 1..=helpers {
                let (started, finished) = (&started, &finished);
                s.spawn(move |_| {
                    started.fetch_add(1, Ordering::AcqRel);
                    work(member);
                    finished.fetch_add(1, Ordering::Release);
                });
            }
            work(0);
            // A helper still inside its last piece ends it soon: wait for it spinning, not
            // asleep. One that has not started finds nothing left; the scope waits for it.
            let t = Instant::now();
            let mut k = 0u32;
            while finished.load(Ordering::Acquire) < started.load(Ordering::Acquire) {
                std::hint::spin_loop();
                k = k.wrapping_add(1);
                if k % 64 == 0 && t.elapsed() > TEAM_SPIN {
                    break;
                }
            }
        });
    }
}

/// Runs `f(i, item)` once for each of `items` (the first [`limits::MAX_CHUNKS`] of them), on
/// the team of `pool`: each member takes its own consecutive items first, then what is left of
/// the others' (`queue::take_share`).
pub(crate) fn team_items<T: Send>(
    pool: &rayon::ThreadPool,
    shares: &mut [crate::renderer::queue::Share],
    items: impl Iterator<Item = T>,
    f: &(dyn Fn(usize, T) + Sync),
) {
    let mut cells: [std::sync::Mutex<Option<T>>; limits::MAX_CHUNKS] =
        std::array::from_fn(|_| std::sync::Mutex::new(None));
    let mut n = 0;
    for (cell, item) in cells.iter_mut().zip(items) {
        *cell.get_mut().unwrap_or_else(|e| e.into_inner()) = Some(item);
        n += 1;
    }
    crate::renderer::queue::share_out(shares, n);
    let shares = &*shares;
    Team::of(pool).run(n.saturating_sub(1), &|member| {
        while let Some(r) = crate::renderer::queue::take_share(shares, member, 1) {
            for i in r {
                let item = cells
                    .get(i)
                    .and_then(|c| c.lock().unwrap_or_else(|e| e.into_inner()).take());
                if let Some(item) = item {
                    f(i, item);
                }
            }
        }
    });
}

/// How many tiles a member of the tile phase's team takes from the queue at once: a 64-pixel
/// tile's worth of pixels. Each take is an atomic read-modify-write, a full fence that waits for
/// the last tiles' stores to the target to drain, so tiny tiles are taken several at a time
/// (see [`Workers`] on a fence per tile).
pub(crate) fn tiles_per_job(tile: u32) -> usize {
    (4096 / (tile as usize * tile as usize)).max(1)
}
