//! `gilo bench spectral`: ns per call of the fixed-size spectral path (`gilo_core::small`)
//! against the general path (`HybridOperator`, `stochastic`), on one core, in one run.

use clap::Args;
use gilo_core::GiloError;
use gilo_core::hybrid::HybridOperator;
use gilo_core::small::{
    Lobe1, Lobe2, SmallHybrid, hybrid_apply_into, hybrid_compose_into, lobes1_from_mixture, sample_hybrid_apply_into,
};
use gilo_core::stochastic::sample_hybrid_apply;
use gilo_core::synthetic::{Rng, spectral_bench_case};
use gilo_report::median_seconds;
use serde_json::json;
use std::hint::black_box;

/// Options of `gilo bench spectral`.
#[derive(Args)]
pub struct BenchSpectralArgs {
    /// Calls per timed repetition.
    #[arg(long, default_value_t = 20_000)]
    calls: usize,
    /// Timed repetitions per variant (the median is reported).
    #[arg(long, default_value_t = 5)]
    repeats: usize,
}

/// Runs the benchmark on a one-thread pool and prints one JSON object of ns per call.
pub fn run(a: BenchSpectralArgs) -> Result<(), GiloError> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .map_err(|e| GiloError::InvalidArgument(format!("cannot start a one-thread pool: {e}")))?;
    pool.install(|| measure(&a))
}

fn measure(a: &BenchSpectralArgs) -> Result<(), GiloError> {
    let (off, diag, input) = spectral_bench_case(&mut Rng::new(7))?;
    let op = HybridOperator::new(off, diag)?;
    let small = SmallHybrid::from_operator(&op)?;
    let mut g = Vec::new();
    lobes1_from_mixture(&input, &mut g)?;
    let calls = a.calls.max(1);
    let ns = |f: &mut dyn FnMut() -> Result<(), GiloError>| -> Result<f64, GiloError> {
        Ok(median_seconds(a.repeats, || (0..calls).try_for_each(|_| f()))?.1 * 1e9 / calls as f64)
    };
    let mut out1 = vec![Lobe1::default(); small.output_len(g.len())];
    let (n_off, n_diag) = small.compose_lens(&small);
    let (mut c_off, mut c_diag) = (vec![Lobe2::default(); n_off], vec![Lobe1::default(); n_diag]);
    let mut rng = Rng::new(11);
    let rows = json!({
        "case": "hybrid operator of 8 off-diagonal + 6 diagonal lobes, 4-lobe spectrum, 1 core",
        "apply_ns": {
            "small": ns(&mut || hybrid_apply_into(&small, &g, &mut out1).map(|n| { black_box(n); }))?,
            "general": ns(&mut || op.apply(&input).map(|u| { black_box(u); }))?,
        },
        "compose_ns": {
            "small": ns(&mut || hybrid_compose_into(&small, &small, &mut c_off, &mut c_diag).map(|n| { black_box(n); }))?,
            "general": ns(&mut || op.compose(&op).map(|k| { black_box(k); }))?,
        },
        "sample4_ns": {
            "small": ns(&mut || sample_hybrid_apply_into(&small, &g, 4, &mut rng, &mut out1).map(|n| { black_box(n); }))?,
            "general": ns(&mut || sample_hybrid_apply(&op, &input, 4, &mut rng).map(|u| { black_box(u); }))?,
        },
    });
    println!("{}", serde_json::to_string_pretty(&rows).map_err(|e| GiloError::Format(e.to_string()))?);
    Ok(())
}
