//! All integration tests in one binary (one link instead of one per file), a module per area.
//! The allocation-counting tests are the exception: `tests/alloc.rs` installs a counting global
//! allocator, which would count every other test's allocations too, so they stay a binary of
//! their own.

mod support;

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
