//! `gilo`: the command-line front end over the gilo crates. Each subcommand is a thin layer:
//! parse arguments, read files (errors name the file), call the library, write atomically.
//! Any error prints `gilo: <file>: <problem>` on stderr and exits with code 2.

mod args;
mod bench_core;
mod bench_fit;
mod bench_raster;
mod bench_scene;
mod bench_spectral;
mod demo;
mod env;
mod fit;
mod mix;
mod poisson;
mod poisson_demo;
mod prt;
mod prt_kernel;
mod prt_report;
mod reference;
mod render;
mod scene;
mod spectral;
mod spectral_compare;
mod spectral_render;

use clap::{Parser, Subcommand};
use gilo_core::GiloError;
use std::process::ExitCode;

/// Gaussian integral linear operators: precomputed operators as N-d Gaussian mixtures.
#[derive(Parser)]
#[command(name = "gilo", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Closed-form mixture algebra: eval, apply, compose, condition, marginal, integrate, info.
    #[command(subcommand)]
    Mix(mix::MixCommand),
    /// Fits mixtures to images and slice stacks.
    #[command(subcommand)]
    Fit(fit::FitCommand),
    /// Precomputed Poisson kernels: reference, fit, solve, and the WoS baseline.
    #[command(subcommand)]
    Poisson(poisson::PoissonCommand),
    /// Reference files of any pipeline: merging the parts of a sharded run.
    #[command(subcommand)]
    Reference(reference::ReferenceCommand),
    /// Fluorescent spectral materials: fitted spectra, hybrid operators, closed-form colours.
    #[command(subcommand)]
    Spectral(spectral::SpectralCommand),
    /// Environment maps: equirect ↔ octahedral conversion that conserves ∫L dω.
    #[command(subcommand)]
    Env(env::EnvCommand),
    /// Meshes for the PRT and spectral pipelines: lightmap atlases and the CPU reference render.
    #[command(subcommand)]
    Scene(scene::SceneCommand),
    /// Precomputed radiance transfer on diffuse meshes: transport, ground truth, baselines,
    /// relighting and the comparison page.
    #[command(subcommand)]
    Prt(prt::PrtCommand),
    /// Measured speed summaries (ratios within one run).
    #[command(subcommand)]
    Bench(BenchCommand),
    /// Runs the main pipeline on the embedded default data.
    Demo(demo::DemoArgs),
}

#[derive(Subcommand)]
enum BenchCommand {
    /// Pairs per second of apply against the plain O(I·J) loop.
    Core(bench_core::BenchCoreArgs),
    /// The fit quality table: envmaps at 25/100/400 lobes against the equal-float baseline.
    Fit(bench_fit::BenchFitArgs),
    /// Lobes/s and Gaussian-pixel evaluations/s of the rasteriser: CPU, naive loop, GPU.
    Raster(bench_raster::BenchRasterArgs),
    /// Rays/s of closest-hit and occlusion queries on the BVH against brute force.
    Scene(bench_scene::BenchSceneArgs),
    /// ns per call of the fixed-size spectral path (apply, compose, sample) against the general one.
    Spectral(bench_spectral::BenchSpectralArgs),
}

fn run(cli: Cli) -> Result<(), GiloError> {
    match cli.command {
        Command::Mix(cmd) => mix::run(cmd),
        Command::Fit(cmd) => fit::run(cmd),
        Command::Poisson(cmd) => poisson::run(cmd),
        Command::Reference(cmd) => reference::run(cmd),
        Command::Spectral(cmd) => spectral::run(cmd),
        Command::Env(cmd) => env::run(cmd),
        Command::Scene(cmd) => scene::run(cmd),
        Command::Prt(cmd) => prt::run(cmd),
        Command::Bench(BenchCommand::Core(a)) => bench_core::run(a),
        Command::Bench(BenchCommand::Fit(a)) => bench_fit::run(a),
        Command::Bench(BenchCommand::Raster(a)) => bench_raster::run(a),
        Command::Bench(BenchCommand::Scene(a)) => bench_scene::run(a),
        Command::Bench(BenchCommand::Spectral(a)) => bench_spectral::run(a),
        Command::Demo(a) => demo::run(a),
    }
}

/// Restores the default SIGPIPE action, so that `gilo ... | head` ends quietly like any Unix
/// tool instead of panicking on a closed stdout (Rust ignores SIGPIPE by default).
#[cfg(unix)]
fn default_sigpipe() {
    // SAFETY: called once at start-up, before any thread exists; SIG_DFL is a valid action.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

#[cfg(not(unix))]
fn default_sigpipe() {}

fn main() -> ExitCode {
    default_sigpipe();
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_env("GILO_LOG")
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .init();
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("gilo: {e}");
            ExitCode::from(2)
        }
    }
}
