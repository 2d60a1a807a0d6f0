//! GPU (wgpu/WGSL; lavapipe in CI) against the CPU path: forward and backward parity, masks,
//! chunking under a small binding budget (bands, lobe batches, pair splits), 2D dispatch past
//! 65,535 workgroups, a whole-image lobe. Skips without an adapter unless GILO_REQUIRE_GPU=1.

mod common;

use common::*;
use gilo_core::Mixture;
use gilo_raster::render::render_mixture_report;
use gilo_raster::{ANY_BIT, Backend, Filter, Image, LobeGrads, MaskImage, PatchMask, RenderOptions, render_backward};

fn both(m: &Mixture, o: &RenderOptions) -> (Image, Image) {
    let mut o = o.clone();
    o.backend = Backend::Gpu;
    let (g, rg) = render_mixture_report(m, &o).unwrap();
    o.backend = Backend::Cpu;
    let (c, rc) = render_mixture_report(m, &o).unwrap();
    eprintln!("  gpu {:.3} s {:?} | cpu {:.3} s {:?}", rg.seconds, rg.stats, rc.seconds, rc.stats);
    (g, c)
}

fn assert_parity(g: &Image, c: &Image, what: &str) -> f64 {
    let diff = g.max_abs_diff(c).unwrap() as f64;
    let scale = c.max_abs() as f64;
    eprintln!("{what}: max |GPU − CPU| = {diff:.3e}, max |value| = {scale:.3e}, ratio {:.2e}", diff / scale.max(1e-30));
    assert!(g.data.iter().all(|v| v.is_finite()));
    assert!(diff <= 1e-5 * scale, "{what}: {diff} > 1e-5 × {scale}");
    diff / scale.max(1e-30)
}

fn grads_parity(g: &LobeGrads, c: &LobeGrads, what: &str) {
    for (name, a, b) in [("weight", &g.weight, &c.weight), ("mean", &g.mean, &c.mean), ("cov", &g.cov, &c.cov)] {
        let scale = b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let diff = a.iter().zip(b).fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
        eprintln!(
            "{what} ∂L/∂{name}: max |GPU − CPU| = {diff:.3e} (scale {scale:.3e}, ratio {:.2e})",
            diff / scale.max(1e-30)
        );
        assert!(diff <= 1e-4 * scale + 1e-30, "{what} {name}: {diff} vs scale {scale}");
    }
}

#[test]
fn forward_parity_channels_filters() {
    if !gpu_or_skip("forward_parity") {
        return;
    }
    let domain = [-1.0, -1.0, 1.0, 1.0];
    for (c, filter) in [(1, Filter::Point), (2, Filter::Pixel), (3, Filter::Point), (4, Filter::Pixel)] {
        let m = random_mixture(100 + c as u64, 2500, c, domain, 0.005, 0.1);
        let mut o = RenderOptions::new(200, 150, domain);
        o.filter = filter;
        let (g, cpu) = both(&m, &o);
        assert_parity(&g, &cpu, &format!("C={c} {filter}"));
    }
}

#[test]
fn mask_parity() {
    if !gpu_or_skip("mask_parity") {
        return;
    }
    let domain = [0.0, 0.0, 1.0, 1.0];
    let m = random_mixture(9, 800, 3, domain, 0.01, 0.2);
    let (w, h) = (120u32, 90u32);
    let mut o = RenderOptions::new(w, h, domain);
    o.mask = Some(PatchMask {
        mask: MaskImage { width: w, height: h, ids: (0..w * h).map(|p| (p % w / 30 + p / w / 45) % 4).collect() },
        patch_ids: (0..m.len() as u32).map(|k| k % 4).collect(),
    });
    let (g, c) = both(&m, &o);
    assert_parity(&g, &c, "mask");
    // Bit-set ids (ANY_BIT): pixels hold sets of bits, lobes add where they share one.
    let mk = o.mask.as_mut().unwrap();
    mk.mask.ids = (0..w * h).map(|p| [0b111, 0b011, 0b101, 0][((p % w / 30 + p / w / 45) % 4) as usize]).collect();
    mk.patch_ids = (0..m.len() as u32).map(|k| ANY_BIT | (1 << (k % 3))).collect();
    let (g, c) = both(&m, &o);
    assert_parity(&g, &c, "bit mask");
}

#[test]
fn chunking_under_small_binding_budget() {
    if !gpu_or_skip("chunking") {
        return;
    }
    // 512² RGB is 3 MiB; a 256 KiB binding cap forces 22 image bands, lobe batches of 4096
    // and pair-budget splits, and the result must still equal the CPU path.
    let domain = [0.0, 0.0, 1.0, 1.0];
    let m = random_mixture(77, 20_000, 3, domain, 0.5 / 512.0, 6.0 / 512.0);
    let mut big = m.clone();
    big.push(&[3.0, 2.0, 1.0], &[0.5, 0.5], &[4.0, 0.0, 0.0, 4.0]).unwrap(); // covers everything
    let mut o = RenderOptions::new(512, 512, domain);
    let (g_plain, c) = both(&big, &o);
    let base = assert_parity(&g_plain, &c, "unchunked 512² RGB");
    o.tuning.max_binding_bytes = Some(256 << 10);
    o.tuning.max_pairs = 5_000;
    let (g, c2) = both(&big, &o);
    assert_parity(&g, &c2, "chunked 512² RGB");
    assert!(c.data.iter().zip(&c2.data).all(|(a, b)| a.to_bits() == b.to_bits()));
    let d = g.max_abs_diff(&g_plain).unwrap();
    eprintln!("chunked vs unchunked GPU: max diff {d:.3e} (base ratio {base:.2e})");
    assert!(d as f64 <= 1e-5 * c.max_abs() as f64);
}

#[test]
fn backward_parity_and_2d_dispatch() {
    if !gpu_or_skip("backward_parity") {
        return;
    }
    let domain = [0.0, 0.0, 1.0, 1.0];
    let (w, h) = (160u32, 128u32);
    let mut rng = Rng::new(4);
    for (c, filter, masked) in [(1, Filter::Point, false), (3, Filter::Pixel, true), (4, Filter::Point, true)] {
        let m = random_mixture(50 + c as u64, 300, c, domain, 0.01, 0.12);
        let mut o = RenderOptions::new(w, h, domain);
        o.filter = filter;
        if masked {
            o.mask = Some(PatchMask {
                mask: MaskImage { width: w, height: h, ids: (0..w * h).map(|p| u32::from(p % w > w / 3)).collect() },
                patch_ids: (0..m.len() as u32).map(|k| if c == 4 { ANY_BIT | (1 + k % 2) } else { k % 2 }).collect(),
            });
            if c == 4 {
                // Bit-set ids: pixel bits 0b01 on the left third, 0b11 elsewhere.
                o.mask.as_mut().unwrap().mask.ids = (0..w * h).map(|p| if p % w > w / 3 { 3 } else { 1 }).collect();
            }
        }
        let dl = Image::from_data(w, h, c, (0..(w * h) as usize * c).map(|_| rng.uniform(-1.0, 1.0) as f32).collect())
            .unwrap();
        o.backend = Backend::Gpu;
        let g = render_backward(&m, &o, &dl).unwrap();
        o.backend = Backend::Cpu;
        let cpu = render_backward(&m, &o, &dl).unwrap();
        grads_parity(&g, &cpu, &format!("C={c} {filter} mask={masked}"));
    }
    // 70,000 lobes: the backward dispatch needs a 2D grid (65,535 groups per dimension max).
    let m = random_mixture(8, 70_000, 1, domain, 0.3 / 256.0, 2.0 / 256.0);
    let dl = Image::from_data(256, 256, 1, (0..256 * 256).map(|_| rng.uniform(-1.0, 1.0) as f32).collect()).unwrap();
    let mut o = RenderOptions::new(256, 256, domain);
    o.backend = Backend::Gpu;
    let t = std::time::Instant::now();
    let g = render_backward(&m, &o, &dl).unwrap();
    let tg = t.elapsed().as_secs_f64();
    o.backend = Backend::Cpu;
    let t = std::time::Instant::now();
    let cpu = render_backward(&m, &o, &dl).unwrap();
    eprintln!("70k-lobe backward: gpu {tg:.2} s, cpu {:.2} s", t.elapsed().as_secs_f64());
    grads_parity(&g, &cpu, "70k lobes");
}

#[test]
fn scale_on_gpu_proves_chunking() {
    if !gpu_or_skip("scale_on_gpu") {
        return;
    }
    // 2·10⁵ lobes into 1024² RGB under a 4 MiB binding cap: bands, several lobe batches and
    // sort sub-blocks; the full 10⁶ × 2048² case runs in `benches/raster.rs`.
    let domain = [0.0, 0.0, 1.0, 1.0];
    let m = random_mixture(21, 200_000, 3, domain, 0.4 / 1024.0, 4.0 / 1024.0);
    let mut o = RenderOptions::new(1024, 1024, domain);
    o.tuning.max_binding_bytes = Some(4 << 20);
    let (g, c) = both(&m, &o);
    assert_parity(&g, &c, "2e5 lobes 1024² RGB, 4 MiB bindings");
}
