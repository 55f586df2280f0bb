//! All integration tests in one binary (one link instead of one per file), a module per area.
//! `alloc` installs the binary's global allocator, which counts only in child processes of its
//! own tests (see there).

mod support;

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
