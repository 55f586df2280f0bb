//! A renderer keeps its buffers across frames: once warm, a frame allocates only the per-frame
//! lists that borrow the caller's target (every tile's colour and depth row slices, and the
//! tiles).
//!
//! The counting allocator below is the global allocator of the whole test binary, but it counts
//! only in a child process: each test here runs itself again, alone, in a new process of this
//! binary, and checks that child's result. In the shared process the count could not be told
//! apart from the other tests' allocations (the frames measured run on the renderer's worker
//! threads, so a per-thread count would miss them); there, and so for every other test, the
//! allocator is the system allocator (Rust's default) behind one relaxed load.

use std::alloc::{GlobalAlloc, Layout, System};
use std::process::Command;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use tegula::{Framebuffer, RenderOptions, Renderer, Shading};

use crate::support;

/// Counts allocations while [`COUNTING`] is set, then hands them to the system allocator.
struct Counting;

/// Set in the child process only (see [`alone`]).
static COUNTING: AtomicBool = AtomicBool::new(false);
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: every call is forwarded unchanged to `System`, which upholds `GlobalAlloc`'s contract.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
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

/// Marks the child process of [`alone`].
const CHILD: &str = "TEGULA_ALLOC_TEST_CHILD";

/// In the test process: runs this module's test `name` alone (`--exact`, one test thread) in a
/// new process of this test binary, fails if it fails there, and returns false. In that child:
/// starts the count and returns true, so the test measures. No other test runs in the child, so
/// every allocation counted is the measured test's.
fn alone(name: &str) -> bool {
    if std::env::var_os(CHILD).is_some() {
        COUNTING.store(true, Ordering::Relaxed);
        let before = ALLOCATIONS.load(Ordering::Relaxed);
        drop(std::hint::black_box(Box::new(0u64)));
        assert!(
            ALLOCATIONS.load(Ordering::Relaxed) > before,
            "the counting allocator is not the global one"
        );
        return true;
    }
    // The test's path inside the binary: this module's path without the crate name.
    let test = format!("{}::{name}", module_path!().split_once("::").unwrap().1);
    let out = Command::new(std::env::current_exe().unwrap())
        .args([test.as_str(), "--exact", "--test-threads=1"])
        .env(CHILD, "1")
        .output()
        .unwrap();
    let log = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{test}, run alone:\n{log}");
    // A filter that matched nothing would pass too.
    assert!(
        log.contains(" 1 passed;"),
        "{test} did not run alone:\n{log}"
    );
    false
}

#[test]
fn warm_frames_allocate_only_the_target_lists() {
    if !alone("warm_frames_allocate_only_the_target_lists") {
        return;
    }
    let scenes = [
        support::load_spec(&support::find_model("spot/cow.obj").unwrap()),
        tegula::demo::demo_scene().0,
    ];
    // Every renderer is kept to the end: a dropped renderer's pool threads exit in their own
    // time, and a thread's exit allocates (its thread-locals' teardown), which a loaded machine
    // delays into a later renderer's counted frames.
    let mut renderers = Vec::new();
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
            renderers.push(r);
        }
    }
}

#[test]
fn alternating_sparse_middling_and_dense_scenes_allocate_no_tile_buffers() {
    if !alone("alternating_sparse_middling_and_dense_scenes_allocate_no_tile_buffers") {
        return;
    }
    // At this size the automatic tile size picks 32 for the sparse cube, 48 for the 400
    // triangles of transparency_d_tr and 64 for the dense teapot; a renderer that alternates
    // between them keeps a worker for each.
    let scenes = [
        "cube/cube.obj",
        "transparency_d_tr/tr-and-d-issue-43.obj",
        "teapot/teapot.obj",
    ]
    .map(|m| support::load_spec(&support::find_model(m).unwrap()));
    let (w, h) = (640, 360);
    let sizes = scenes
        .each_ref()
        .map(|s| tegula::auto_tile_size(s.triangles.len(), w, h));
    assert_eq!(sizes, [32, 48, 64]);
    let cams = scenes.each_ref().map(support::spec_camera);
    let mut r = Renderer::new(RenderOptions {
        threads: 1,
        ..RenderOptions::default()
    })
    .unwrap();
    let mut fb = Framebuffer::new(w, h, false).unwrap();
    let frame = |r: &mut Renderer, fb: &mut Framebuffer| {
        for (s, c) in scenes.iter().zip(&cams) {
            r.render(s, c, fb).unwrap();
        }
    };
    for _ in 0..2 {
        frame(&mut r, &mut fb);
    }
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    for _ in 0..3 {
        frame(&mut r, &mut fb);
    }
    let per_frame = (ALLOCATIONS.load(Ordering::Relaxed) - before) as f64 / 9.0;
    assert!(per_frame <= 1.0, "{per_frame} allocations per frame");
}
