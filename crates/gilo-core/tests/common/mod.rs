//! The core tests' helpers: probes and error measures for the closed-form tests (random mixtures
//! and quadrature come from `gilo_core::synthetic` and `gilo_core::quadrature`), and random
//! spectral operators at realistic scales (wavelengths in nm) with dense grids for the hybrid
//! and stochastic tests.
// Each test binary compiles this module and uses a subset of it and of its re-exports.
#![allow(dead_code, unused_imports)]

use gilo_core::Mixture;
use gilo_core::hybrid::HybridOperator;
pub use gilo_core::quadrature::integrate_box;
pub use gilo_core::synthetic::{Rng, random_kernel, random_mixture, random_spd};

/// A weight in `[lo, hi)` per channel; the caller's first lobe is made negative so that every
/// mixture has mixed signs.
fn weights(rng: &mut Rng, channels: usize, lo: f64, hi: f64, negative: bool) -> Vec<f64> {
    (0..channels).map(|_| if negative { -rng.uniform(0.05, 0.3) * hi } else { rng.uniform(lo, hi) }).collect()
}

/// A fluorescence kernel `K_off(λo, λi)`: absorption at λi in 300–600 nm, re-emission 20–150 nm
/// redder, σ 5–60 nm on each axis, correlation in ±0.6, mixed-sign weights.
pub fn off_kernel(rng: &mut Rng, n: usize, channels: usize) -> Mixture {
    let mut k = Mixture::new_kernel(2, 1, channels).unwrap();
    for l in 0..n {
        let li = rng.uniform(300.0, 600.0);
        let (so, si) = (rng.uniform(5.0, 60.0), rng.uniform(5.0, 60.0));
        let c = rng.uniform(-0.6, 0.6) * so * si;
        let w = weights(rng, channels, -0.05, 0.3, l == 0);
        k.push(&w, &[li + rng.uniform(20.0, 150.0), li], &[so * so, c, c, si * si]).unwrap();
    }
    k
}

/// A 1-d spectrum of `n` lobes with means in 300–830 nm, σ in `sigma` nm, mixed-sign weights.
pub fn spectrum(rng: &mut Rng, n: usize, channels: usize, sigma: (f64, f64)) -> Mixture {
    let mut m = Mixture::new(1, channels).unwrap();
    for l in 0..n {
        let s = rng.uniform(sigma.0, sigma.1);
        let w = weights(rng, channels, -0.2, 1.0, l == 0);
        m.push(&w, &[rng.uniform(300.0, 830.0)], &[s * s]).unwrap();
    }
    m
}

/// A reflectance diagonal `r(λ)`: σ 10–80 nm.
pub fn diag(rng: &mut Rng, n: usize, channels: usize) -> Mixture {
    spectrum(rng, n, channels, (10.0, 80.0))
}

/// An input spectrum `g(λ)`: σ 3–50 nm.
pub fn input(rng: &mut Rng, n: usize, channels: usize) -> Mixture {
    spectrum(rng, n, channels, (3.0, 50.0))
}

/// A random hybrid operator with `n_off` off-diagonal and `n_diag` diagonal lobes.
pub fn operator(rng: &mut Rng, n_off: usize, n_diag: usize, channels: (usize, usize)) -> HybridOperator {
    HybridOperator::new(off_kernel(rng, n_off, channels.0), diag(rng, n_diag, channels.1)).unwrap()
}

/// An XYZ-like 3-channel colour matching weighting: x̄ has a main lobe near 600 nm and a
/// secondary one near 445 nm, ȳ two lobes near 555 nm and z̄ two near 450 nm; a lobe weights only
/// its own channel.
pub fn cmf() -> Mixture {
    let mut m = Mixture::new(1, 3).unwrap();
    for (w, mu, s) in [
        ([1.056, 0.0, 0.0], 599.8, 37.9),
        ([0.362, 0.0, 0.0], 442.0, 16.0),
        ([-0.065, 0.0, 0.0], 501.1, 20.4),
        ([0.0, 0.821, 0.0], 568.8, 46.9),
        ([0.0, 0.286, 0.0], 530.9, 16.3),
        ([0.0, 0.0, 1.217], 437.0, 11.8),
        ([0.0, 0.0, 0.681], 459.0, 26.0),
    ] {
        m.push(&w, &[mu], &[s * s]).unwrap();
    }
    m
}

/// A uniform grid of spacing `h` covering ±10σ around every lobe of every mixture, on every
/// coordinate: a Riemann sum on it integrates these Gaussians to rounding (the error of the rule
/// for a Gaussian of width σ is about `2 exp(−2π² σ²/h²)`).
pub fn grid(ms: &[&Mixture], h: f64) -> Vec<f64> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for m in ms {
        let d = m.dim();
        for l in m.lobes() {
            for a in 0..d {
                let s = l.cov[a * d + a].sqrt();
                lo = lo.min(l.mean[a] - 10.0 * s);
                hi = hi.max(l.mean[a] + 10.0 * s);
            }
        }
    }
    let n = ((hi - lo) / h).ceil() as usize + 1;
    (0..n).map(|k| lo + k as f64 * h).collect()
}

/// `m` evaluated at each point of `xs` (1-d), `[point][channel]`.
pub fn values(m: &Mixture, xs: &[f64]) -> Vec<Vec<f64>> {
    let ev = m.evaluator().unwrap();
    xs.iter()
        .map(|&x| {
            let mut out = vec![0.0; m.channels()];
            ev.eval_into(&[x], &mut out).unwrap();
            out
        })
        .collect()
}

/// Channel `c` of a value with `channels` entries, broadcasting a 1-channel value.
pub fn ch(v: &[f64], c: usize) -> f64 {
    v[if v.len() == 1 { 0 } else { c }]
}

/// Asserts `|a − b| ≤ tol · scale` entrywise, with a message naming `what`.
pub fn assert_close(a: &[f64], b: &[f64], scale: f64, tol: f64, what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: lengths");
    for (k, (x, y)) in a.iter().zip(b).enumerate() {
        assert!((x - y).abs() <= tol * scale, "{what}[{k}]: {x} vs {y} (scale {scale}, tol {tol})");
    }
}

/// Largest |value|.
pub fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |m, x| m.max(x.abs()))
}

/// `m` (a 1-d mixture) at the points `xs`, flattened `[point][channel]` after broadcasting to
/// `channels`.
pub fn sampled(m: &Mixture, xs: &[f64], channels: usize) -> Vec<f64> {
    values(m, xs).iter().flat_map(|v| (0..channels).map(|c| ch(v, c)).collect::<Vec<_>>()).collect()
}

/// A box that holds essentially all the mass of every lobe of `m` on the coordinates `coords`.
pub fn support_box(mixtures: &[(&Mixture, &[usize])], sigmas: f64) -> (Vec<f64>, Vec<f64>) {
    let d = mixtures[0].1.len();
    let mut lo = vec![f64::INFINITY; d];
    let mut hi = vec![f64::NEG_INFINITY; d];
    for (m, coords) in mixtures {
        let n = m.dim();
        for lobe in m.lobes() {
            for (a, &c) in coords.iter().enumerate() {
                let s = sigmas * lobe.cov[c * n + c].sqrt();
                lo[a] = lo[a].min(lobe.mean[c] - s);
                hi[a] = hi[a].max(lobe.mean[c] + s);
            }
        }
    }
    (lo, hi)
}

/// Evaluates channel `c` of `m` at `p`.
pub fn value(m: &Mixture, p: &[f64], c: usize) -> f64 {
    m.eval(p).unwrap()[c]
}

/// Max |a − b| relative to max |b| over the given points.
pub fn max_rel_error(pairs: &[(f64, f64)]) -> f64 {
    let scale = pairs.iter().fold(0.0f64, |s, (_, b)| s.max(b.abs())).max(1e-300);
    pairs.iter().fold(0.0f64, |e, (a, b)| e.max((a - b).abs())) / scale
}

/// A few deterministic probe points in [-1.2, 1.2]^d.
pub fn probe_points(rng: &mut Rng, n: usize, d: usize) -> Vec<Vec<f64>> {
    (0..n).map(|_| (0..d).map(|_| rng.uniform(-1.2, 1.2)).collect()).collect()
}
