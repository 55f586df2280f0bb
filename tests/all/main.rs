//! All integration tests in one binary (one link instead of one per file), a module per area.
//! `alloc` installs the binary's global allocator, which counts only in child processes of its
//! own tests (see there).

mod support;

// The binary's chart module, whose unit test runs here: the binary itself has no test target
// (`test = false`), which saves the test build one link of the whole library.
#[path = "../../src/bin/tegula/chart.rs"]
#[allow(dead_code)]
mod chart;

mod alloc;
mod cli;
mod determinism;
mod exactness;
mod filter;
mod fuzz_corpus;
mod knobs;
mod llvmpipe;
mod obj;
mod pipeline;
mod robustness;
mod shading;
mod simd;
mod sweeps;
