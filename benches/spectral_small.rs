//! Nanoseconds per call of the fixed-size spectral path (`gilo_core::small`) against the general
//! path (`HybridOperator`, `stochastic`) in the same run, on `synthetic::spectral_bench_case`: a
//! hybrid operator of 8 off-diagonal + 6 diagonal lobes applied to a 4-lobe spectrum (MATH.md
//! §7), composed with itself, and sampled with n = 4 (the paper's Eq. 20).

// `criterion_group!` expands to undocumented public functions.
#![allow(missing_docs)]

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use gilo::core::hybrid::HybridOperator;
use gilo::core::small::{self, Lobe1, Lobe2, SmallHybrid};
use gilo::core::stochastic;
use gilo::core::synthetic::{Rng, spectral_bench_case};
use std::hint::black_box;

fn spectral_small(c: &mut Criterion) {
    let (off, diag, input) = spectral_bench_case(&mut Rng::new(7)).expect("bench case");
    let op = HybridOperator::new(off, diag).expect("operator");
    let sh = SmallHybrid::from_operator(&op).expect("small operator");
    let mut g = Vec::new();
    small::lobes1_from_mixture(&input, &mut g).expect("spectrum");
    let mut out = vec![Lobe1::default(); sh.output_len(g.len())];
    let (n_off, n_diag) = sh.compose_lens(&sh);
    let (mut coff, mut cdiag) = (vec![Lobe2::default(); n_off], vec![Lobe1::default(); n_diag]);

    let mut group = c.benchmark_group("spectral_small");
    group.bench_function(BenchmarkId::new("apply", "small"), |b| {
        b.iter(|| small::hybrid_apply_into(black_box(&sh), black_box(&g), &mut out).expect("apply"))
    });
    group.bench_function(BenchmarkId::new("apply", "general"), |b| {
        b.iter(|| op.apply(black_box(&input)).expect("apply"))
    });
    group.bench_function(BenchmarkId::new("compose", "small"), |b| {
        b.iter(|| small::hybrid_compose_into(black_box(&sh), black_box(&sh), &mut coff, &mut cdiag).expect("compose"))
    });
    group.bench_function(BenchmarkId::new("compose", "general"), |b| {
        b.iter(|| op.compose(black_box(&op)).expect("compose"))
    });
    let mut rng = Rng::new(1);
    group.bench_function(BenchmarkId::new("sample_n4", "small"), |b| {
        b.iter(|| {
            small::sample_hybrid_apply_into(black_box(&sh), black_box(&g), 4, &mut rng, &mut out).expect("sample")
        })
    });
    group.bench_function(BenchmarkId::new("sample_n4", "general"), |b| {
        b.iter(|| stochastic::sample_hybrid_apply(black_box(&op), black_box(&input), 4, &mut rng).expect("sample"))
    });
    group.finish();
}

criterion_group!(benches, spectral_small);
criterion_main!(benches);
