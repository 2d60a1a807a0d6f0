//! `gilo reference ...`: reference files of any pipeline, e.g. the parts of a sharded run.

use clap::{Args, Subcommand};
use gilo_core::GiloError;
use gilo_core::io::merge_reference_files;
use serde_json::json;
use std::path::PathBuf;

/// The `gilo reference` subcommands.
#[derive(Subcommand)]
pub enum ReferenceCommand {
    /// Joins the parts 0..N of a sharded reference (`--shard K/N`) into the file one unsharded run
    /// writes, bit for bit; a missing, repeated or mismatched part writes nothing.
    Merge(MergeArgs),
}

/// `gilo reference merge`.
#[derive(Args)]
pub struct MergeArgs {
    /// The parts, in any order.
    #[arg(required = true)]
    parts: Vec<PathBuf>,
    /// Output reference file (.safetensors).
    #[arg(short, long)]
    output: PathBuf,
}

/// Runs one `gilo reference` subcommand.
pub fn run(cmd: ReferenceCommand) -> Result<(), GiloError> {
    match cmd {
        ReferenceCommand::Merge(a) => {
            let start = std::time::Instant::now();
            let merged = merge_reference_files(&a.parts, &a.output)?;
            let seconds = start.elapsed().as_secs_f64();
            tracing::info!(parts = a.parts.len(), seconds, output = %a.output.display(), "reference merged");
            println!(
                "{}",
                json!({"kind": merged.kind, "parts": a.parts.len(), "layout": merged.layout, "counts": merged.counts,
                       "seconds": seconds})
            );
        }
    }
    Ok(())
}
