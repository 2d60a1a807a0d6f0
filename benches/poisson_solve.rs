//! The Poisson solve in the same run: the shipped star kernel (3000 lobes) and the demo's 500
//! random input lobes (the paper's timing case), on the CPU at 128² and 512². Timed: a solve by
//! a solver made once, and making the solver (interior, unit response and, when asked, the
//! layer), for
//! - the pairs splatted with mass culling at 1e-6, with and without the boundary layer (which
//!   adds reading the boundary values and interpolating the layer's pixels);
//! - the conditional solve ([`gilo_poisson::conditional`]: no pairs, nothing culled), with the
//!   layer.

// `criterion_group!` expands to undocumented public functions.
#![allow(missing_docs)]

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use gilo_core::cull::CullPolicy;
use gilo_poisson::Domain;
use gilo_poisson::demo::random_input;
use gilo_poisson::solve::{SolveMethod, SolveSettings, Solver};
use gilo_raster::render::Backend;
use std::hint::black_box;
use std::path::Path;

fn poisson_solve(c: &mut Criterion) {
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("crates/gilo-cli/data/poisson_star_kernel.safetensors");
    let kernel = gilo_core::io::read_mixture(&file).expect("the shipped star kernel");
    let domain = Domain::builtin("star").expect("star");
    let g = random_input(500, 9).expect("input");
    let culled = SolveSettings {
        method: SolveMethod::Pairs,
        cull: CullPolicy { mass_eps: Some(1e-6), sigma_k: None },
        ..SolveSettings::exact(Backend::Cpu)
    };
    let no_layer = SolveSettings { boundary_layer: false, ..culled };
    let conditional = SolveSettings { method: SolveMethod::Conditional, ..SolveSettings::exact(Backend::Cpu) };
    let variants = [("pairs, no layer", &no_layer), ("pairs, layer", &culled), ("conditional, layer", &conditional)];
    let mut group = c.benchmark_group("poisson_solve");
    group.sample_size(10);
    for size in [128u32, 512] {
        let mut pixels = 0;
        for (name, settings) in variants {
            let solver = Solver::new(&kernel, &domain, (size, size), settings).expect("solver");
            pixels = pixels.max(solver.boundary_layer().map_or(0, |l| l.len()));
            group.bench_function(BenchmarkId::new(format!("solve {size}²"), name), |b| {
                b.iter(|| solver.solve(black_box(&g)).expect("solve"))
            });
        }
        for (name, settings) in variants {
            group.bench_function(BenchmarkId::new(format!("solver {size}²"), name), |b| {
                b.iter(|| Solver::new(&kernel, &domain, (size, size), settings).expect("solver"))
            });
        }
        println!("{size}²: {pixels} layer pixels");
    }
    group.finish();
}

criterion_group!(benches, poisson_solve);
criterion_main!(benches);
