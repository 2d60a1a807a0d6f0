//! Rasteriser throughput (gilo-raster): Gaussian-pixel evaluations/s of the CPU path for
//! (10⁴, 10⁵, 10⁶ lobes) × (512², 2048²) RGB, the CPU path against a naive every-lobe-every-pixel
//! loop, and the CPU path against the GPU pipeline (lavapipe here). Criterion reports
//! evaluations/s as its throughput; a one-shot summary at the end adds lobes/s, the ratios, the
//! estimated fraction of vector peak, and the 10⁶-lobe 2048² RGB render on the GPU (set
//! GILO_BENCH_SKIP_GPU_SCALE=1 to skip that one, which takes minutes on lavapipe).

// `criterion_group!` expands to undocumented public functions.
#![allow(missing_docs)]

use criterion::{Criterion, Throughput};
use gilo_raster::bench::{BenchOptions, bench_mixture, bench_mixture_sigma, naive_render, summary};
use gilo_raster::gpu::{self, Availability};
use gilo_raster::{Backend, RenderOptions, render_mixture, render_mixture_report};
use std::time::{Duration, Instant};

fn opts(side: u32, backend: Backend) -> RenderOptions {
    let mut o = RenderOptions::new(side, side, [0.0, 0.0, 1.0, 1.0]);
    o.backend = backend;
    o
}

fn evaluations(m: &gilo_core::Mixture, o: &RenderOptions) -> u64 {
    render_mixture_report(m, o).expect("render").1.stats.evaluations
}

fn main() {
    let mut c = Criterion::default()
        .sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(3))
        .configure_from_args();

    let mut g = c.benchmark_group("raster_cpu");
    for n in [10_000usize, 100_000, 1_000_000] {
        let m = bench_mixture(n, 1).expect("mixture");
        for side in [512u32, 2048] {
            let o = opts(side, Backend::Cpu);
            g.throughput(Throughput::Elements(evaluations(&m, &o)));
            g.bench_function(format!("{n}_lobes_{side}px"), |b| b.iter(|| render_mixture(&m, &o).expect("render")));
        }
    }
    g.finish();

    let mut g = c.benchmark_group("raster_naive_vs_cpu");
    let m = bench_mixture(1_000, 2).expect("mixture");
    let o = opts(256, Backend::Cpu);
    g.throughput(Throughput::Elements(1_000 * 256 * 256));
    g.bench_function("naive_1000_lobes_256px", |b| b.iter(|| naive_render(&m, &o).expect("naive")));
    g.throughput(Throughput::Elements(evaluations(&m, &o)));
    g.bench_function("cpu_1000_lobes_256px", |b| b.iter(|| render_mixture(&m, &o).expect("render")));
    g.finish();

    let gpu_ready = matches!(gpu::context(), Availability::Ready(_));
    if gpu_ready {
        let mut g = c.benchmark_group("raster_gpu_vs_cpu");
        let m = bench_mixture(10_000, 3).expect("mixture");
        for backend in [Backend::Gpu, Backend::Cpu] {
            let o = opts(512, backend);
            g.throughput(Throughput::Elements(evaluations(&m, &o)));
            g.bench_function(format!("{backend}_10000_lobes_512px"), |b| {
                b.iter(|| render_mixture(&m, &o).expect("render"))
            });
        }
        g.finish();
    } else {
        eprintln!("raster bench: no GPU adapter, skipping the GPU comparison");
    }
    c.final_summary();

    let s = summary(&BenchOptions { repeats: 1, gpu: gpu_ready.then_some((10_000, 512)), ..Default::default() })
        .expect("summary");
    println!("\n{}", s.table());

    if gpu_ready && std::env::var("GILO_BENCH_SKIP_GPU_SCALE").is_err() {
        // Pixel-scale lobes (σ 0.4–4 px at 2048²), as the CPU scale test uses.
        let m = bench_mixture_sigma(1_000_000, 4, 0.5 / 2048.0, 4.0 / 2048.0).expect("mixture");
        let start = Instant::now();
        let (gimg, rep) = render_mixture_report(&m, &opts(2048, Backend::Gpu)).expect("gpu render");
        let tg = start.elapsed().as_secs_f64();
        let start = Instant::now();
        let cimg = render_mixture(&m, &opts(2048, Backend::Cpu)).expect("cpu render");
        let tc = start.elapsed().as_secs_f64();
        let diff = gimg.max_abs_diff(&cimg).expect("same shape");
        println!(
            "scale: 10⁶ lobes into 2048² RGB on the GPU ({}): {tg:.1} s ({} tile pairs, {} batches); CPU {tc:.2} s; max |GPU−CPU|/max|CPU| = {:.2e}",
            rep.device,
            rep.stats.pairs,
            rep.stats.chunks,
            diff as f64 / cimg.max_abs() as f64
        );
    }
}
