//! `gilo bench raster`: lobes/s and Gaussian-pixel evaluations/s of the rasteriser's CPU path,
//! against a naive every-lobe-every-pixel loop and against the GPU pipeline, in one run.

use crate::args::parse_list;
use clap::Args;
use gilo_core::GiloError;
use gilo_raster::bench::{BenchOptions, summary};
use gilo_report::write_json;
use std::path::PathBuf;

/// Options of `gilo bench raster`.
#[derive(Args)]
pub struct BenchRasterArgs {
    /// Lobe counts of the CPU grid, comma-separated.
    #[arg(long, default_value = "10000,100000,1000000")]
    lobes: String,
    /// Square image sides of the CPU grid, comma-separated.
    #[arg(long, default_value = "512,2048")]
    sides: String,
    /// Timed repetitions per case (the median is reported).
    #[arg(long, default_value_t = 3)]
    repeats: usize,
    /// Lobes and side of the naive-loop comparison.
    #[arg(long, default_value = "1000,256")]
    naive: String,
    /// Lobes and side of the GPU-vs-CPU comparison.
    #[arg(long, default_value = "100000,512")]
    gpu: String,
    /// Skip the GPU comparison.
    #[arg(long)]
    no_gpu: bool,
    /// Also write the figures as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
}

fn pair(s: &str, what: &str) -> Result<(usize, u32), GiloError> {
    let v: Vec<usize> = parse_list(s, what)?;
    match v[..] {
        [n, side] if side > 0 && side <= u32::MAX as usize => Ok((n, side as u32)),
        _ => Err(GiloError::InvalidArgument(format!("{what}: expected LOBES,SIDE, got \"{s}\""))),
    }
}

/// Runs the benchmark and prints the table.
pub fn run(a: BenchRasterArgs) -> Result<(), GiloError> {
    let opts = BenchOptions {
        lobes: parse_list(&a.lobes, "--lobes")?,
        sides: parse_list(&a.sides, "--sides")?,
        repeats: a.repeats,
        naive: pair(&a.naive, "--naive")?,
        gpu: if a.no_gpu { None } else { Some(pair(&a.gpu, "--gpu")?) },
    };
    let s = summary(&opts)?;
    print!("{}", s.table());
    if let Some(path) = &a.json {
        write_json(path, &s.to_json())?;
    }
    Ok(())
}
