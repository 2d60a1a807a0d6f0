//! The PRT kernel runtime against SH relighting in the same run: the built-in plane-occluders
//! scene (12×12 ground) at R = 8, a kernel of F ≈ 9 floats per vertex fitted once (200
//! iterations per chart, outside the timing), and a sky of 3 lobes (the paper's smallest input).
//! Timed: the closed-form apply over every chart, with and without mass culling; the merged
//! masked splat of the 64² lightmap; the per-vertex evaluation; and `sh:3` relighting of the
//! same environment (its texel projection prepared outside the timing).

// `criterion_group!` expands to undocumented public functions.
#![allow(missing_docs)]

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use gilo_core::Mixture;
use gilo_core::cull::CullPolicy;
use gilo_core::io::Shard;
use gilo_prt::charts::ChartAtlas;
use gilo_prt::kernel::TransportKernel;
use gilo_prt::kernel_fit::{KernelFitOptions, KernelSize, fit_kernel};
use gilo_prt::operator::{FitOptions, Method, prepare_env_mixture, project, relight};
use gilo_prt::scene::PrtScene;
use gilo_prt::transport::{Transport, TransportOptions, compute_transport};
use gilo_raster::render::Backend;
use std::hint::black_box;
use std::sync::atomic::AtomicBool;

fn prt_kernel(c: &mut Criterion) {
    let scene = PrtScene::plane_occluders(12, None).expect("scene");
    let options = TransportOptions { res: 8, bounces: 0, spp: 2, bounce_rays: 1, seed: 1 };
    let run = compute_transport(&scene, &options, Shard::WHOLE, "bench", None, None, &|_| {}).expect("transport");
    let transport = Transport::from_set(&run.set).expect("transport");
    let provenance = run.set.provenance.clone();
    let atlas = ChartAtlas::new(&scene, 64).expect("atlas");
    let fit = KernelFitOptions { size: KernelSize::FloatsPerVertex(9.0), iterations: 200, seed: 1 };
    let (_, fitted) =
        fit_kernel(&transport, &atlas, &fit, Backend::Cpu, None, &AtomicBool::new(false), &|_| {}).expect("fit");
    let (kernels, _) = fitted.expect("finished");
    let kernel =
        TransportKernel::new(kernels, &atlas, 8, &provenance.scene_hash, serde_json::json!({})).expect("kernel");
    let mut env = Mixture::new(2, 3).expect("env");
    for (mean, s) in [([0.5, 0.9], 0.1), ([0.3, 0.6], 0.15), ([0.7, 0.4], 0.05)] {
        env.push(&[1.0, 0.9, 0.8], &mean, &[s * s, 0.0, 0.0, s * s]).expect("lobe");
    }
    let all = CullPolicy::default();
    let culled = CullPolicy { mass_eps: Some(1e-6), sigma_k: None };
    let lit = kernel.apply(&env, &all).expect("apply");
    let sh = project(transport.clone(), provenance, Method::Sh(3), FitOptions { iterations: 0, seed: 1 }, &|_| {})
        .expect("sh");
    let sh_env = prepare_env_mixture(&sh, &env).expect("sh env");

    let mut group = c.benchmark_group("prt_kernel");
    group.bench_function(BenchmarkId::new("apply", "all pairs"), |b| {
        b.iter(|| kernel.apply(black_box(&env), &all).expect("apply"))
    });
    group.bench_function(BenchmarkId::new("apply", "mass cull 1e-6"), |b| {
        b.iter(|| kernel.apply(black_box(&env), &culled).expect("apply"))
    });
    group.bench_function(BenchmarkId::new("splat", "64² merged masked"), |b| {
        b.iter(|| kernel.splat_lightmap(&atlas, black_box(&lit), Backend::Cpu, None).expect("splat"))
    });
    group.bench_function(BenchmarkId::new("vertices", "kernel"), |b| {
        b.iter(|| kernel.vertex_radiance(black_box(&lit)).expect("vertices"))
    });
    group.bench_function(BenchmarkId::new("vertices", "sh:3"), |b| {
        b.iter(|| relight(black_box(&sh), black_box(&sh_env)).expect("sh relight"))
    });
    group.finish();
}

criterion_group!(benches, prt_kernel);
criterion_main!(benches);
