//! Shared test utilities: a seeded RNG, random SPD mixtures and Gauss–Legendre quadrature.
#![allow(dead_code)]

use gilo::core::Mixture;

pub use gilo::core::synthetic::Rng;

/// A random SPD matrix `R diag(s) Rᵀ + jitter` with eigenvalues in [lo, hi].
pub fn random_spd(rng: &mut Rng, d: usize, lo: f64, hi: f64) -> Vec<f64> {
    // Random lower-triangular factor with a positive diagonal, scaled into range.
    let mut a = vec![0.0; d * d];
    for i in 0..d {
        for j in 0..=i {
            a[i * d + j] = if i == j { rng.uniform(0.8, 1.0) } else { rng.uniform(-0.25, 0.25) };
        }
    }
    let mut c = vec![0.0; d * d];
    for i in 0..d {
        for j in 0..d {
            c[i * d + j] = (0..d).map(|k| a[i * d + k] * a[j * d + k]).sum();
        }
    }
    let scale = rng.uniform(lo, hi);
    c.iter_mut().for_each(|v| *v *= scale);
    c
}

/// A random mixture with `n` lobes, means in [-1, 1]^d and covariance scales in [lo, hi].
pub fn random_mixture(rng: &mut Rng, n: usize, dim: usize, channels: usize, lo: f64, hi: f64) -> Mixture {
    let mut m = Mixture::new(dim, channels).unwrap();
    for _ in 0..n {
        let w: Vec<f64> = (0..channels).map(|_| rng.uniform(-0.5, 1.5)).collect();
        let mean: Vec<f64> = (0..dim).map(|_| rng.uniform(-1.0, 1.0)).collect();
        m.push(&w, &mean, &random_spd(rng, dim, lo, hi)).unwrap();
    }
    m
}

/// A random kernel with `nx` output and `ny` input coordinates.
pub fn random_kernel(rng: &mut Rng, n: usize, nx: usize, ny: usize, channels: usize) -> Mixture {
    let mut m = random_mixture(rng, n, nx + ny, channels, 0.25, 0.6);
    m.set_out_dim(Some(nx)).unwrap();
    m
}

/// Composite tensor-product Gauss–Legendre quadrature of `f` over the box [lo, hi]:
/// `panels` panels of `order` nodes per axis.
pub fn integrate_box(f: &mut dyn FnMut(&[f64]) -> f64, lo: &[f64], hi: &[f64], panels: usize, order: usize) -> f64 {
    let d = lo.len();
    let rule = gilo_core::quadrature::gauss_legendre(order);
    let mut nodes: Vec<Vec<(f64, f64)>> = Vec::with_capacity(d);
    for k in 0..d {
        let h = (hi[k] - lo[k]) / panels as f64;
        let mut axis = Vec::with_capacity(panels * order);
        for p in 0..panels {
            let c = lo[k] + (p as f64 + 0.5) * h;
            for (x, w) in &rule {
                axis.push((c + 0.5 * h * x, 0.5 * h * w));
            }
        }
        nodes.push(axis);
    }
    let per = panels * order;
    let total = per.pow(d as u32);
    let mut point = vec![0.0; d];
    let mut sum = 0.0;
    for idx in 0..total {
        let mut r = idx;
        let mut weight = 1.0;
        for k in 0..d {
            let (x, w) = nodes[k][r % per];
            r /= per;
            point[k] = x;
            weight *= w;
        }
        sum += weight * f(&point);
    }
    sum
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
