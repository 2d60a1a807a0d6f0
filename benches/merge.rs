//! Clustering time against the lobe count N ∈ {1e3, 3e3, 1e4, 3e4, 1e5} for both reductions of
//! `gilo_fit::merge`, reducing N → N/4 in 3D: Runnalls over 12 nearest neighbours, and
//! Goldberger–Roweis (Runnalls start, 8 candidate clusters, at most 5 rounds). The lobes are
//! spread at a constant density, so the neighbourhoods look alike at every N.

// `criterion_group!` expands to undocumented public functions.
#![allow(missing_docs)]

use criterion::{BenchmarkId, Criterion, SamplingMode, Throughput, criterion_group, criterion_main};
use gilo::core::Mixture;
use gilo::core::synthetic::{Rng, spread_input};
use gilo_fit::merge::{self, GoldbergerOptions, RunnallsOptions, Target};
use std::time::Duration;

const SIZES: [usize; 5] = [1_000, 3_000, 10_000, 30_000, 100_000];

/// `n` isotropic 3D lobes over a cube whose volume grows with `n` (about 1000 lobes per 10³).
fn case(n: usize) -> Mixture {
    let extent = 10.0 * (n as f64 / 1000.0).cbrt();
    spread_input(&mut Rng::new(n as u64), n, 3, extent, 0.3).expect("bench mixture")
}

fn clustering(c: &mut Criterion) {
    let mut group = c.benchmark_group("merge_3d_to_quarter");
    group.sample_size(10).sampling_mode(SamplingMode::Flat).warm_up_time(Duration::from_millis(500));
    let gr = GoldbergerOptions { max_iters: 5, ..GoldbergerOptions::default() };
    for n in SIZES {
        let m = case(n);
        group.throughput(Throughput::Elements(n as u64));
        group.measurement_time(Duration::from_secs_f64(2.0 + n as f64 * 1e-4));
        group.bench_with_input(BenchmarkId::new("runnalls_knn12", n), &m, |b, m| {
            b.iter(|| merge::reduce_runnalls(m, Target::Count(n / 4), &RunnallsOptions::default()).expect("runnalls"))
        });
        group.bench_with_input(BenchmarkId::new("goldberger_roweis_5it", n), &m, |b, m| {
            b.iter(|| merge::reduce_goldberger(m, n / 4, &gr).expect("goldberger"))
        });
    }
    group.finish();
}

criterion_group!(benches, clustering);
criterion_main!(benches);
