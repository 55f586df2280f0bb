//! The `tegula` command line: `render` a model (or the built-in demo) to a PNG, `bench` the
//! peer scene of `SCENE_SPEC.md`, `compare` two renders, time point `lights`, and `chart` speed
//! against accuracy.
//!
//! This file holds the command list and the dispatch; each command lives in its own module
//! (its arguments beside it), the options they share in [`common`], the chart drawing in
//! [`chart`].

mod bench;
mod chart;
mod common;
mod compare;
mod knobs;
mod lights;
mod render;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "tegula",
    version,
    about = "A tile-based binning software rasterizer"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Render an OBJ model (with its MTL materials), or the built-in demo scene, to a PNG.
    Render(render::RenderArgs),
    /// Render the SCENE_SPEC.md peer benchmark scene repeatedly and time it.
    Bench(bench::BenchArgs),
    /// Compare two renders (PREFIX.png + PREFIX.depth.f32): coverage mismatches split into
    /// partial (PREFIX.partial.png of either) and unexplained, depth error, colour PSNR. Exits 1
    /// when a mismatch is unexplained.
    Compare(compare::CompareArgs),
    /// Frame time against point-light count, forward and deferred shading interleaved: prints a
    /// markdown table and writes an SVG chart with the crossover marked.
    Lights(lights::LightsArgs),
    /// Speed against accuracy: renders models under every knob setting, measures median frame
    /// time and error against a supersampled ray-cast reference, writes a table, JSON lines and
    /// one SVG chart per model with the Pareto front (and llvmpipe's point when available).
    Chart(knobs::ChartArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let r = match cli.cmd {
        Cmd::Render(a) => render::render(a),
        Cmd::Bench(a) => bench::bench(a),
        Cmd::Compare(a) => compare::compare(a),
        Cmd::Lights(a) => lights::lights(a),
        Cmd::Chart(a) => knobs::knob_chart(a),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("tegula: error: {e}");
            ExitCode::FAILURE
        }
    }
}
