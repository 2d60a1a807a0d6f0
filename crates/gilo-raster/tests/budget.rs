//! The global error budget (`RenderOptions::budget`): the L1 bound it promises holds against an
//! untruncated render, it does less work than the uniform cutoff at the same bound, and both
//! backends splat the same per-lobe cutoffs.

mod common;

use common::*;
use gilo_core::Mixture;
use gilo_raster::render::render_mixture_report;
use gilo_raster::{Backend, MaskImage, PatchMask, RenderOptions};

/// Lobes like an operator's output: weights over six decades (some negative), footprints from
/// sub-tile to a quarter of the image, all well inside the frame so the pixel sum is the integral.
fn operator_like(seed: u64, n: usize, channels: usize) -> Mixture {
    let mut rng = Rng::new(seed);
    let mut m = Mixture::new(2, channels).unwrap();
    for _ in 0..n {
        // Independent scales per channel, so a lobe heavy in one channel can be light in another.
        let w: Vec<f64> = (0..channels).map(|_| 10f64.powf(rng.uniform(-6.0, 0.0)) * rng.uniform(-0.2, 1.0)).collect();
        let s = 10f64.powf(rng.uniform(-2.2, -0.9));
        let mean = [rng.uniform(0.35, 0.65), rng.uniform(0.35, 0.65)];
        m.push(&w, &mean, &cov(s, s * rng.uniform(0.3, 1.0), rng.uniform(0.0, 3.0))).unwrap();
    }
    m
}

fn opts(backend: Backend) -> RenderOptions {
    let mut o = RenderOptions::new(256, 256, [-0.5, -0.5, 1.5, 1.5]);
    o.backend = backend;
    o
}

/// Per-channel `∫|a − b|` as the pixel sum times the pixel area.
fn l1_per_channel(a: &gilo_raster::Image, b: &gilo_raster::Image) -> Vec<f64> {
    let c = a.channels;
    let area = (2.0 / 256.0) * (2.0 / 256.0);
    let mut out = vec![0.0; c];
    for (i, (x, y)) in a.data.iter().zip(&b.data).enumerate() {
        out[i % c] += (*x as f64 - *y as f64).abs() * area;
    }
    out
}

#[test]
fn the_budget_bound_holds_and_saves_work() {
    let m = operator_like(11, 400, 3);
    let mass = m.abs_mass();
    let mut exact_opts = opts(Backend::Cpu);
    exact_opts.tolerance = 1e-15;
    let (exact, _) = render_mixture_report(&m, &exact_opts).unwrap();
    for eps in [1e-2, 1e-3, 1e-4] {
        let mut uniform = opts(Backend::Cpu);
        uniform.tolerance = eps;
        let (u_img, u_rep) = render_mixture_report(&m, &uniform).unwrap();
        let mut budget = opts(Backend::Cpu);
        budget.budget = Some(eps);
        let (b_img, b_rep) = render_mixture_report(&m, &budget).unwrap();
        let (eu, eb) = (l1_per_channel(&u_img, &exact), l1_per_channel(&b_img, &exact));
        eprintln!(
            "ε {eps:e}: uniform τ lobes {} pairs {} L1/S {:.2e} | budget lobes {} pairs {} L1/S {:.2e}",
            u_rep.stats.lobes,
            u_rep.stats.pairs,
            eu[0] / mass[0],
            b_rep.stats.lobes,
            b_rep.stats.pairs,
            eb[0] / mass[0]
        );
        for c in 0..3 {
            // f32 accumulation adds ~1e-7 relative per pixel on top of the truncation.
            let bound = eps * mass[c] * 1.01 + 1e-6 * mass[c];
            assert!(eb[c] <= bound, "ε {eps}, channel {c}: L1 {} > bound {bound}", eb[c]);
        }
        assert!(
            b_rep.stats.pairs < u_rep.stats.pairs && b_rep.stats.lobes < u_rep.stats.lobes,
            "ε {eps}: the budget should bin fewer lobes and pairs than the uniform cutoff"
        );
    }
}

#[test]
fn gpu_splats_the_same_budget() {
    if !gpu_or_skip("gpu_splats_the_same_budget") {
        return;
    }
    let m = operator_like(12, 300, 1);
    let mut o = opts(Backend::Cpu);
    o.budget = Some(1e-3);
    let (cpu, rc) = render_mixture_report(&m, &o).unwrap();
    o.backend = Backend::Gpu;
    let (gpu, rg) = render_mixture_report(&m, &o).unwrap();
    assert_eq!(rc.stats.lobes, rg.stats.lobes);
    let diff = gpu.max_abs_diff(&cpu).unwrap() as f64;
    let scale = cpu.max_abs() as f64;
    eprintln!("budget 1e-3: max |GPU − CPU| {diff:.3e} of {scale:.3e}; lobes {}", rc.stats.lobes);
    assert!(diff <= 1e-5 * scale, "{diff} vs {scale}");
    // In bands and lobe batches under a small binding budget, the same per-lobe cutoffs.
    o.tuning.max_binding_bytes = Some(64 * 1024);
    let (banded, rb) = render_mixture_report(&m, &o).unwrap();
    let diff = banded.max_abs_diff(&cpu).unwrap() as f64;
    eprintln!("  banded: chunks {}, max |GPU − CPU| {diff:.3e}", rb.stats.chunks);
    assert!(diff <= 1e-5 * scale, "banded: {diff} vs {scale}");
}

#[test]
fn a_budget_with_a_mask_keeps_its_bound_and_bad_lobes_are_still_errors() {
    let m = operator_like(13, 200, 1);
    let mut o = opts(Backend::Cpu);
    let ids: Vec<u32> = (0..256 * 256).map(|p| u32::from((p % 256) < 128)).collect();
    o.mask = Some(PatchMask { mask: MaskImage { width: 256, height: 256, ids }, patch_ids: vec![1; m.len()] });
    o.tolerance = 1e-15;
    let (exact, _) = render_mixture_report(&m, &o).unwrap();
    o.budget = Some(1e-3);
    let (cut, _) = render_mixture_report(&m, &o).unwrap();
    let err = l1_per_channel(&cut, &exact)[0];
    assert!(err <= 1.01e-3 * m.abs_mass()[0], "{err}");
    // A light lobe the budget would drop still has its NaN mean reported.
    let mut bad = m.clone();
    bad.push(&[1e-12], &[f64::NAN, 0.5], &cov(0.1, 0.1, 0.0)).unwrap();
    o.mask.as_mut().unwrap().patch_ids.push(1);
    assert!(render_mixture_report(&bad, &o).is_err());
    // Budgets are for renders: the backward pass refuses one.
    let dl = gilo_raster::Image::zeros(256, 256, 1);
    assert!(gilo_raster::render_backward(&m, &o, &dl).is_err());
}

#[test]
fn a_budget_drops_nothing_it_cannot_afford() {
    // Two heavy lobes and a faint one: at ε = 1e-3 the faint one (1e-5 of the mass) is dropped,
    // at ε = 1e-6 it must be kept.
    let mut m = Mixture::new(2, 1).unwrap();
    m.push(&[1.0], &[0.3, 0.5], &cov(0.02, 0.02, 0.0)).unwrap();
    m.push(&[1.0], &[0.7, 0.5], &cov(0.02, 0.01, 0.5)).unwrap();
    m.push(&[2e-5], &[0.5, 0.5], &cov(0.2, 0.2, 0.0)).unwrap();
    let mut o = opts(Backend::Cpu);
    o.budget = Some(1e-3);
    assert_eq!(render_mixture_report(&m, &o).unwrap().1.stats.lobes, 2);
    o.budget = Some(1e-6);
    assert_eq!(render_mixture_report(&m, &o).unwrap().1.stats.lobes, 3);
    o.budget = Some(1.5);
    assert!(render_mixture_report(&m, &o).is_err());
}
