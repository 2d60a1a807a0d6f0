//! `gilo bench core`: pairs per second of apply, engine against the plain O(I·J) loop, with and
//! without culling, all measured in one run (the ratios are what to compare on a noisy machine).

use clap::Args;
use gilo_core::synthetic::apply_bench_case;
use gilo_core::{CullPolicy, GiloError, ops, reference};
use gilo_report::{median_seconds, write_json};
use serde_json::json;

/// Options of `gilo bench core`.
#[derive(Args)]
pub struct BenchCoreArgs {
    /// Kernel lobes.
    #[arg(long, default_value_t = 4000)]
    kernel_lobes: usize,
    /// Input lobes.
    #[arg(long, default_value_t = 1000)]
    input_lobes: usize,
    /// Timed repetitions per variant (the median is reported).
    #[arg(long, default_value_t = 5)]
    repeats: usize,
    /// Also write the figures as JSON here.
    #[arg(long)]
    json: Option<std::path::PathBuf>,
}

/// Runs the benchmark and prints a table.
pub fn run(a: BenchCoreArgs) -> Result<(), GiloError> {
    let mut rows = Vec::new();
    println!("{:<8} {:<14} {:>12} {:>14} {:>10} {:>10}", "case", "variant", "pairs", "pairs/s", "vs naive", "kept");
    for (nx, ny) in [(2, 1), (2, 2)] {
        let (k, g) = apply_bench_case(nx, ny, a.kernel_lobes, a.input_lobes, 7)?;
        let pairs = (k.len() * g.len()) as f64;
        let naive_s = median_seconds(a.repeats.min(3), || reference::apply_naive(&k, &g).map(drop))?.1;
        let variants = [
            ("engine", CullPolicy::NONE),
            ("cull-mass 1e-9", CullPolicy { mass_eps: Some(1e-9), sigma_k: None }),
            ("cull-sigma 3", CullPolicy { mass_eps: None, sigma_k: Some(3.0) }),
        ];
        let case = format!("{}Dx{}D", nx + ny, ny);
        println!(
            "{case:<8} {:<14} {pairs:>12.3e} {:>14.3e} {:>10.2} {:>10}",
            "naive loop",
            pairs / naive_s,
            1.0,
            k.len() * g.len()
        );
        for (label, policy) in variants {
            let mut kept = 0;
            let s = median_seconds(a.repeats, || {
                kept = ops::apply(&k, &g, &policy)?.1.pairs_kept;
                Ok(())
            })?
            .1;
            println!("{case:<8} {label:<14} {pairs:>12.3e} {:>14.3e} {:>10.2} {kept:>10}", pairs / s, naive_s / s);
            rows.push(json!({"case": case, "variant": label, "pairs": pairs, "pairs_per_s": pairs / s, "speedup_vs_naive": naive_s / s, "kept": kept}));
        }
        rows.push(json!({"case": case, "variant": "naive loop", "pairs": pairs, "pairs_per_s": pairs / naive_s, "speedup_vs_naive": 1.0}));
    }
    println!("threads: {}", rayon_threads());
    if let Some(path) = a.json {
        write_json(&path, &json!({"bench": "core apply", "rows": rows}))?;
    }
    Ok(())
}

fn rayon_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}
