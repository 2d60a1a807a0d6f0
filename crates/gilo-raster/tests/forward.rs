//! Forward splatting on the CPU path: agreement with direct evaluation within the documented
//! bound, the cutoff's mass formula, the pixel filter, masks, determinism, chunking, scale.

// Index loops over pixels and channels read more plainly than zipped iterators here.
#![allow(clippy::needless_range_loop)]

mod common;

use common::*;
use gilo_core::Mixture;
use gilo_raster::cpu::SimdLevel;
use gilo_raster::render::{evaluate_direct, render_mixture_report};
use gilo_raster::{ANY_BIT, Backend, Cutoff, Filter, Image, MaskImage, PatchMask, RenderOptions, render_mixture};

fn cpu_opts(w: u32, h: u32, domain: [f64; 4]) -> RenderOptions {
    let mut o = RenderOptions::new(w, h, domain);
    o.backend = Backend::Cpu;
    o
}

#[test]
fn matches_direct_evaluation_within_bound() {
    for (channels, tol, filter) in [(3, 1e-4, Filter::Point), (1, 1e-2, Filter::Pixel), (4, 1e-3, Filter::Point)] {
        let domain = [-1.0, -0.5, 1.0, 1.0];
        let m = random_mixture(7 + channels as u64, 60, channels, domain, 0.01, 0.15);
        let mut o = cpu_opts(96, 72, domain);
        o.tolerance = tol;
        o.filter = filter;
        let img = render_mixture(&m, &o).unwrap();
        let direct = evaluate_direct(&m, &o).unwrap();
        let (trunc, absv) = truncation_bound(&m, &o);
        let worst = assert_within_bound(&img, &direct, &trunc, &absv);
        eprintln!("C={channels} tol={tol} {filter}: worst error/bound = {worst:.3}");
    }
}

#[test]
fn cutoff_mass_matches_formula() {
    // One lobe of mass 2, σ = 24 px, centred: the mass the taper removes, measured on the pixel
    // grid, against the exact dropped fraction and the bound τ.
    let mut m = Mixture::new(2, 1).unwrap();
    let s = 24.0;
    m.push(&[2.0], &[256.0, 256.0], &[s * s, 0.3 * s * s, 0.3 * s * s, 0.8 * s * s]).unwrap();
    let mut o = cpu_opts(512, 512, [0.0, 0.0, 512.0, 512.0]);
    o.tolerance = 1e-15;
    let full = render_mixture(&m, &o).unwrap();
    for tol in [1e-1, 1e-2, 1e-3, 1e-4] {
        o.tolerance = tol;
        let cut = render_mixture(&m, &o).unwrap();
        let dropped: f64 = full.data.iter().zip(&cut.data).map(|(a, b)| (*a - *b) as f64).sum();
        let exact = 2.0 * Cutoff::from_tolerance(tol).unwrap().dropped_fraction();
        let bound = 2.0 * tol;
        eprintln!(
            "tol {tol:e}: measured dropped mass {dropped:.6e}, exact taper formula {exact:.6e}, bound |w|τ = {bound:.1e}"
        );
        assert!(dropped <= bound * 1.01, "dropped {dropped} > bound {bound}");
        assert!((dropped - exact).abs() <= 0.02 * exact + 2e-6, "dropped {dropped} vs {exact}");
    }
}

#[test]
fn pixel_filter_keeps_subpixel_mass() {
    // A lobe of σ = 0.05 px on a pixel corner: point sampling misses it entirely; the pixel
    // filter (σ_eff ≈ 0.29 px) makes it visible. Its sampled sum is Poisson-summation limited:
    // (Σ_i N(i + ½; 0, 0.29²))² ≈ 0.40 at a corner and ≈ 1.9 at a centre.
    let mut m = Mixture::new(2, 1).unwrap();
    m.push(&[1.0], &[10.0, 10.0], &[0.0025, 0.0, 0.0, 0.0025]).unwrap();
    let mut o = cpu_opts(20, 20, [0.0, 0.0, 20.0, 20.0]);
    let point: f64 = render_mixture(&m, &o).unwrap().data.iter().map(|v| *v as f64).sum();
    o.filter = Filter::Pixel;
    let img = render_mixture(&m, &o).unwrap();
    let pixel: f64 = img.data.iter().map(|v| *v as f64).sum();
    eprintln!("sub-pixel lobe: point sum {point:.3e}, pixel-filter sum {pixel:.6}");
    assert!(point < 1e-10);
    assert!((pixel - 0.403).abs() < 0.01, "{pixel}");
    let direct = evaluate_direct(&m, &o).unwrap();
    let (trunc, absv) = truncation_bound(&m, &o);
    assert_within_bound(&img, &direct, &trunc, &absv);
}

#[test]
fn bit_identical_across_runs_levels_and_chunking() {
    let domain = [0.0, 0.0, 1.0, 1.0];
    let m = random_mixture(3, 3000, 3, domain, 0.002, 0.05);
    let mut o = cpu_opts(300, 200, domain);
    let (a, ra) = render_mixture_report(&m, &o).unwrap();
    let b = render_mixture(&m, &o).unwrap();
    assert!(a.data.iter().zip(&b.data).all(|(x, y)| x.to_bits() == y.to_bits()));
    for level in SimdLevel::available() {
        o.tuning.simd = Some(level);
        let c = render_mixture(&m, &o).unwrap();
        assert!(a.data.iter().zip(&c.data).all(|(x, y)| x.to_bits() == y.to_bits()), "{level:?} differs");
    }
    o.tuning.simd = None;
    o.tuning.max_pairs = 500;
    let (d, rd) = render_mixture_report(&m, &o).unwrap();
    eprintln!("unchunked {:?}, chunked {:?}", ra.stats, rd.stats);
    assert!(rd.stats.chunks > 1 && ra.stats.chunks == 1);
    assert_eq!(ra.stats.pairs, rd.stats.pairs);
    assert!(a.data.iter().zip(&d.data).all(|(x, y)| x.to_bits() == y.to_bits()));
}

/// The lobes of `m` whose id is `patch`, rendered alone without a mask.
fn render_patch(m: &Mixture, ids: &[u32], patch: u32, plain: &RenderOptions) -> Image {
    let mut sub = Mixture::new(m.dim(), m.channels()).unwrap();
    for (l, _) in m.lobes().zip(ids).filter(|(_, id)| **id == patch) {
        sub.push(l.weight, l.mean, l.cov).unwrap();
    }
    render_mixture(&sub, plain).unwrap()
}

#[test]
fn mask_selects_patches_in_one_pass() {
    let domain = [0.0, 0.0, 1.0, 1.0];
    let m = random_mixture(11, 200, 2, domain, 0.02, 0.2);
    let (w, h) = (64u32, 48u32);
    let ids: Vec<u32> = (0..m.len() as u32).map(|k| k % 3).collect();
    // Mask: three vertical stripes with ids 0, 1, 2 and a row of id 7 that no lobe has.
    let mask: Vec<u32> = (0..w * h).map(|p| if p / w == 5 { 7 } else { (p % w) * 3 / w }).collect();
    let mut o = cpu_opts(w, h, domain);
    o.mask = Some(PatchMask { mask: MaskImage { width: w, height: h, ids: mask.clone() }, patch_ids: ids.clone() });
    let img = render_mixture(&m, &o).unwrap();
    // Reference: render each patch alone, without a mask, and pick by the mask.
    let plain = cpu_opts(w, h, domain);
    for patch in 0..3u32 {
        let part = render_patch(&m, &ids, patch, &plain);
        for p in 0..(w * h) as usize {
            if mask[p] == patch {
                for c in 0..2 {
                    let (a, b) = (img.data[p * 2 + c], part.data[p * 2 + c]);
                    assert!((a - b).abs() <= 1e-5 * b.abs().max(1.0), "pixel {p}: {a} vs {b}");
                }
            }
        }
    }
    assert!((0..w as usize).all(|i| img.data[(5 * w as usize + i) * 2] == 0.0));
    // Bit-set ids: a pixel holding bits 0b011 takes the lobes of bits 0b001 and 0b010, not 0b100;
    // so the render is the sum of the admitted patches' plain renders.
    let mut bits = o.clone();
    let bmask: Vec<u32> = (0..w * h).map(|p| [0b011, 0b110, 0b111][((p % w) * 3 / w) as usize]).collect();
    bits.mask = Some(PatchMask {
        mask: MaskImage { width: w, height: h, ids: bmask.clone() },
        patch_ids: ids.iter().map(|&k| ANY_BIT | (1 << k)).collect(),
    });
    let bimg = render_mixture(&m, &bits).unwrap();
    let mut expected = vec![0.0f64; bimg.data.len()];
    for patch in 0..3u32 {
        let part = render_patch(&m, &ids, patch, &plain);
        for p in 0..(w * h) as usize {
            if bmask[p] & (1 << patch) != 0 {
                for c in 0..2 {
                    expected[p * 2 + c] += part.data[p * 2 + c] as f64;
                }
            }
        }
    }
    for (p, (a, b)) in bimg.data.iter().zip(&expected).enumerate() {
        assert!((*a as f64 - b).abs() <= 1e-5 * b.abs().max(1.0), "bit mask, value {p}: {a} vs {b}");
    }
    // Wrong sizes are errors.
    let mut bad = o.clone();
    bad.mask.as_mut().unwrap().patch_ids.pop();
    assert!(render_mixture(&m, &bad).is_err());
    let mut bad = o.clone();
    bad.mask.as_mut().unwrap().mask.width = 10;
    assert!(render_mixture(&m, &bad).is_err());
}

#[test]
fn whole_image_lobe_and_channels() {
    for c in 1..=4 {
        let mut m = Mixture::new(2, c).unwrap();
        let w: Vec<f64> = (0..c).map(|k| 1.0 + k as f64).collect();
        m.push(&w, &[0.3, 0.6], &[25.0, 3.0, 3.0, 16.0]).unwrap();
        let o = cpu_opts(160, 100, [0.0, 0.0, 1.0, 1.0]);
        let (img, rep) = render_mixture_report(&m, &o).unwrap();
        assert_eq!(rep.stats.pairs, 10 * 7);
        let direct = evaluate_direct(&m, &o).unwrap();
        let (trunc, absv) = truncation_bound(&m, &o);
        assert_within_bound(&img, &direct, &trunc, &absv);
    }
}

#[test]
fn hard_cases_give_no_nan() {
    let domain = [0.0, 0.0, 1.0, 1.0];
    let mut m = Mixture::new(2, 1).unwrap();
    m.push(&[1.0], &[0.5, 0.5], &cov(1e-4, 1e-4, 0.0)).unwrap(); // near-δ
    m.push(&[-2.0], &[0.3, 0.3], &cov(0.2, 0.2 * 1e-4, 0.7)).unwrap(); // condition 1e8
    m.push(&[1.0], &[0.5, 0.5], &cov(1e4, 1e4, 0.0)).unwrap(); // huge
    m.push(&[1.0], &[1e12, -1e12], &cov(0.1, 0.1, 0.0)).unwrap(); // far away
    m.push(&[0.0], &[0.5, 0.5], &cov(0.1, 0.1, 0.0)).unwrap(); // zero weight
    m.push(&[1e6], &[0.5, 0.2], &cov(1e-3, 2e-3, 1.0)).unwrap(); // big weight
    for filter in [Filter::Point, Filter::Pixel] {
        let mut o = cpu_opts(128, 128, domain);
        o.filter = filter;
        let img = render_mixture(&m, &o).unwrap();
        assert!(img.data.iter().all(|v| v.is_finite()));
        let direct = evaluate_direct(&m, &o).unwrap();
        let (trunc, absv) = truncation_bound(&m, &o);
        // f32 pixel offsets limit a point-sampled lobe of condition κ to a relative error of
        // about 1e-7·√κ·q (lobe.rs docs): 1e8 gives ~0.5%; the pixel filter removes it.
        let mut worst: f64 = 0.0;
        for i in 0..img.data.len() {
            let err = (img.data[i] as f64 - direct.data[i] as f64).abs();
            let bound = trunc.data[i] as f64 + 1e-2 * absv.data[i] as f64 + 1e-30;
            assert!(err <= bound, "{filter} sample {i}: {} vs {}", img.data[i], direct.data[i]);
            worst = worst.max(err / (absv.data[i] as f64 + 1e-30));
        }
        eprintln!("hard cases, {filter}: worst relative error {worst:.2e}");
    }
    // Empty mixture: zeros.
    let e = Mixture::new(2, 3).unwrap();
    let img = render_mixture(&e, &cpu_opts(17, 9, domain)).unwrap();
    assert!(img.data.iter().all(|v| *v == 0.0) && img.data.len() == 17 * 9 * 3);
}

#[test]
fn bad_input_is_an_error() {
    let domain = [0.0, 0.0, 1.0, 1.0];
    let o = cpu_opts(8, 8, domain);
    let m3 = Mixture::new(3, 1).unwrap();
    assert!(render_mixture(&m3, &o).unwrap_err().to_string().contains("2D"));
    let m5 = Mixture::new(2, 5).unwrap();
    assert!(render_mixture(&m5, &o).is_err());
    let mut m = Mixture::new(2, 1).unwrap();
    m.push(&[1.0], &[0.5, 0.5], &[0.1, 0.0, 0.0, 0.1]).unwrap();
    m.push(&[1.0], &[0.5, 0.5], &[0.1, 0.2, 0.2, 0.1]).unwrap();
    let e = render_mixture(&m, &o).unwrap_err().to_string();
    assert!(e.contains("lobe 1"), "{e}");
    let mut n = Mixture::new(2, 1).unwrap();
    n.push(&[f64::NAN], &[0.5, 0.5], &[0.1, 0.0, 0.0, 0.1]).unwrap();
    assert!(render_mixture(&n, &o).is_err());
    for (w, h, d, tol) in [
        (0, 8, domain, 1e-4),
        (8, 8, [1.0, 0.0, 0.0, 1.0], 1e-4),
        (8, 8, [0.0, 0.0, f64::INFINITY, 1.0], 1e-4),
        (8, 8, domain, 0.0),
        (8, 8, domain, 2.0),
    ] {
        let mut o = cpu_opts(w, h, d);
        o.tolerance = tol;
        assert!(render_mixture(&Mixture::new(2, 1).unwrap(), &o).is_err());
    }
}

#[test]
fn million_lobes_into_2048_rgb_cpu() {
    let domain = [0.0, 0.0, 1.0, 1.0];
    let m = random_mixture(42, 1_000_000, 3, domain, 0.4 / 2048.0, 4.0 / 2048.0);
    let o = cpu_opts(2048, 2048, domain);
    let (img, rep) = render_mixture_report(&m, &o).unwrap();
    eprintln!(
        "1e6 lobes, 2048² RGB on CPU: {:.2} s, {:?} ({:.3e} evals/s)",
        rep.seconds,
        rep.stats,
        rep.stats.evaluations as f64 / rep.seconds
    );
    assert!(img.data.iter().all(|v| v.is_finite()));
    let ev = m.evaluator().unwrap();
    let frame = o.frame().unwrap();
    let mut rng = Rng::new(5);
    let mut v = vec![0.0; 3];
    for _ in 0..24 {
        let (i, j) = ((rng.uniform(0.0, 1.0) * 2048.0) as u32, (rng.uniform(0.0, 1.0) * 2048.0) as u32);
        ev.eval_into(&frame.pixel_centre(i, j), &mut v).unwrap();
        for c in 0..3 {
            let r = img.get(i, j, c) as f64;
            // Truncation ≤ τ·Σ|w|·peak is loose; the observed error is far smaller.
            assert!(
                (r - v[c]).abs() <= 1e-4 * v[c].abs() + 1e-3 * v[c].abs().max(1.0),
                "({i},{j},{c}): {r} vs {}",
                v[c]
            );
        }
    }
}
