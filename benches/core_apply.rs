//! Pairs per second of apply (MATH.md §2): 3D kernel × 1D input and 4D × 2D, with and without
//! culling, against the plain O(I·J) loop of `gilo_core::reference`, all in one run.

// `criterion_group!` expands to undocumented public functions.
#![allow(missing_docs)]

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use gilo::core::synthetic::apply_bench_case;
use gilo::core::{CullPolicy, ops, reference};

fn apply_pairs(c: &mut Criterion) {
    for (nx, ny) in [(2, 1), (2, 2)] {
        let (kernel, input) = apply_bench_case(nx, ny, 4000, 500, 7).expect("bench case");
        let mut group = c.benchmark_group(format!("apply_{}Dx{}D", nx + ny, ny));
        group.sample_size(10);
        group.throughput(Throughput::Elements((kernel.len() * input.len()) as u64));
        let policies = [
            ("engine", CullPolicy::NONE),
            ("cull_mass_1e-9", CullPolicy { mass_eps: Some(1e-9), sigma_k: None }),
            ("cull_sigma_3", CullPolicy { mass_eps: None, sigma_k: Some(3.0) }),
        ];
        for (name, policy) in policies {
            group.bench_function(BenchmarkId::from_parameter(name), |b| {
                b.iter(|| ops::apply(&kernel, &input, &policy).expect("apply"))
            });
        }
        group.bench_function(BenchmarkId::from_parameter("naive_loop"), |b| {
            b.iter(|| reference::apply_naive(&kernel, &input).expect("naive"))
        });
        group.finish();
    }
}

criterion_group!(benches, apply_pairs);
criterion_main!(benches);
