//! A renderer keeps its buffers across frames: once warm, a frame allocates only the per-frame
//! lists that borrow the caller's target (every tile's colour and depth row slices, and the
//! tiles).

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

/// Counts allocations, then hands them to the system allocator.
struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: every call is forwarded unchanged to `System`, which upholds `GlobalAlloc`'s contract.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: forwarded with the caller's layout.
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        // SAFETY: `p` came from `System.alloc` with this layout.
        unsafe { System.dealloc(p, l) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

mod support;
use tegula::pipeline::Shading;
use tegula::{Framebuffer, RenderOptions, Renderer};

#[test]
fn warm_frames_allocate_only_the_target_lists() {
    let scenes = [
        support::load_spec(&support::find_model("spot/cow.obj").unwrap()),
        tegula::demo::demo_scene().0,
    ];
    for scene in &scenes {
        let cam = support::spec_camera(scene);
        for (threads, shading, samples) in [
            (1, Shading::Deferred, 1),
            (2, Shading::Deferred, 1),
            (2, Shading::Forward, 1),
            (2, Shading::Deferred, 4),
        ] {
            let mut r = Renderer::new(RenderOptions {
                threads,
                shading,
                samples,
                ..RenderOptions::default()
            })
            .unwrap();
            let mut fb = Framebuffer::new(640, 360, true).unwrap();
            for _ in 0..2 {
                r.render(scene, &cam, &mut fb).unwrap();
            }
            let before = ALLOCATIONS.load(Ordering::Relaxed);
            for _ in 0..3 {
                r.render(scene, &cam, &mut fb).unwrap();
            }
            let per_frame = (ALLOCATIONS.load(Ordering::Relaxed) - before) as f64 / 3.0;
            // The tile list (each tile's colour and depth window). With several threads rayon's
            // work-stealing deques may also grow now and then, depending on the schedule (seen:
            // up to 6 per frame on a loaded machine); one list per tile would be 500 and more.
            let allowed = if threads == 1 { 1.0 } else { 16.0 };
            assert!(
                per_frame <= allowed,
                "{threads} threads, {shading:?}, {samples} samples: {per_frame} allocations per frame"
            );
        }
    }
}
