//! The Poisson solve with and without its boundary layer, in the same run: the shipped star
//! kernel (3000 lobes) and the demo's 500 random input lobes (the paper's timing case), mass
//! culling at 1e-6, on the CPU at 128² and 512². Timed: a solve by a solver made once (the
//! normalised solve alone, and with the layer, which adds reading the boundary values and the
//! interpolation of the layer's pixels), and making the solver (interior, unit response and,
//! when asked, the layer).

// `criterion_group!` expands to undocumented public functions.
#![allow(missing_docs)]

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use gilo_core::cull::CullPolicy;
use gilo_poisson::Domain;
use gilo_poisson::demo::random_input;
use gilo_poisson::solve::{SolveSettings, Solver};
use gilo_raster::render::Backend;
use std::hint::black_box;
use std::path::Path;

fn poisson_solve(c: &mut Criterion) {
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("crates/gilo-cli/data/poisson_star_kernel.safetensors");
    let kernel = gilo_core::io::read_mixture(&file).expect("the shipped star kernel");
    let domain = Domain::builtin("star").expect("star");
    let g = random_input(500, 9).expect("input");
    let culled = SolveSettings {
        cull: CullPolicy { mass_eps: Some(1e-6), sigma_k: None },
        ..SolveSettings::exact(Backend::Cpu)
    };
    let no_layer = SolveSettings { boundary_layer: false, ..culled };
    let mut group = c.benchmark_group("poisson_solve");
    group.sample_size(10);
    for size in [128u32, 512] {
        let with = Solver::new(&kernel, &domain, (size, size), &culled).expect("solver");
        let without = Solver::new(&kernel, &domain, (size, size), &no_layer).expect("solver");
        let pixels = with.boundary_layer().map_or(0, |l| l.len());
        for (name, solver) in [("no layer", &without), ("layer", &with)] {
            group.bench_function(BenchmarkId::new(format!("solve {size}²"), name), |b| {
                b.iter(|| solver.solve(black_box(&g)).expect("solve"))
            });
        }
        for (name, settings) in [("no layer", &no_layer), ("layer", &culled)] {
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
