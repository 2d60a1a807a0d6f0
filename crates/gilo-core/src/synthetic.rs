//! Seeded synthetic mixtures for benches, demos and tests: every random choice takes a seed.

use crate::error::Result;
use crate::mixture::Mixture;

/// SplitMix64, a small deterministic generator (Steele, Lea & Flood 2014).
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    /// A generator seeded with `seed`.
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    /// The generator's state; `Rng::new(state)` continues the same sequence (for checkpoints).
    pub fn state(&self) -> u64 {
        self.0
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform integer in `0..n` (`n ≥ 1`).
    pub fn below(&mut self, n: usize) -> usize {
        ((self.next_u64() >> 11) as f64 / (1u64 << 53) as f64 * n as f64) as usize % n.max(1)
    }

    /// Uniform in `[lo, hi)`.
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// A kernel with `n` lobes over `nx` output and `ny` input coordinates whose input means spread
/// over `[0, extent]^ny` and output means over `[-1, 1]^nx`, with diagonal-dominant covariances
/// of standard deviation about `sigma`: the shape of a fitted transport or Poisson kernel.
pub fn spread_kernel(rng: &mut Rng, n: usize, nx: usize, ny: usize, extent: f64, sigma: f64) -> Result<Mixture> {
    let d = nx + ny;
    let mut k = Mixture::new_kernel(d, nx, 1)?;
    let mut mean = vec![0.0; d];
    let mut cov = vec![0.0; d * d];
    for _ in 0..n {
        for (a, m) in mean.iter_mut().enumerate() {
            *m = if a < nx { rng.uniform(-1.0, 1.0) } else { rng.uniform(0.0, extent) };
        }
        cov.fill(0.0);
        for a in 0..d {
            cov[a * d + a] = (sigma * rng.uniform(0.5, 1.5)).powi(2);
        }
        // Couple the first output axis to the first input axis, as transport kernels do.
        let c = 0.5 * (cov[0] * cov[nx * d + nx]).sqrt() * rng.uniform(-1.0, 1.0);
        cov[nx] = c;
        cov[nx * d] = c;
        k.push(&[rng.uniform(-0.2, 1.0)], &mean, &cov)?;
    }
    Ok(k)
}

/// An input mixture of `n` isotropic lobes over `[0, extent]^dim` with standard deviation
/// about `sigma`.
pub fn spread_input(rng: &mut Rng, n: usize, dim: usize, extent: f64, sigma: f64) -> Result<Mixture> {
    let mut g = Mixture::new(dim, 1)?;
    let mut cov = vec![0.0; dim * dim];
    for _ in 0..n {
        let mean: Vec<f64> = (0..dim).map(|_| rng.uniform(0.0, extent)).collect();
        let s = (sigma * rng.uniform(0.5, 1.5)).powi(2);
        for a in 0..dim {
            cov[a * dim + a] = s;
        }
        g.push(&[rng.uniform(0.1, 1.0)], &mean, &cov)?;
    }
    Ok(g)
}

/// The apply benchmark problem used by `gilo bench core` and `benches/core_apply.rs`:
/// `n_kernel` kernel lobes over `(nx, ny)` and `n_input` input lobes, spread so that a typical
/// input lobe overlaps a few percent of the kernel.
pub fn apply_bench_case(
    nx: usize,
    ny: usize,
    n_kernel: usize,
    n_input: usize,
    seed: u64,
) -> Result<(Mixture, Mixture)> {
    let mut rng = Rng::new(seed);
    let kernel = spread_kernel(&mut rng, n_kernel, nx, ny, 10.0, 0.1)?;
    let input = spread_input(&mut rng, n_input, ny, 10.0, 0.1)?;
    Ok((kernel, input))
}

/// The spectral hybrid benchmark problem of `benches/spectral_small.rs` (MATH.md §7), over
/// wavelengths in nm: an off-diagonal kernel of 8 fluorescence lobes (absorption at λi in
/// 300–600, re-emission 20–150 nm redder, σ 5–60, correlation in ±0.6, mixed-sign weights), a
/// diagonal of 6 reflectance lobes (means 300–830, σ 20–80, mixed-sign weights) and a 4-lobe
/// input spectrum (means 300–830, σ 1–80). Returns `(off, diag, input)`.
pub fn spectral_bench_case(rng: &mut Rng) -> Result<(Mixture, Mixture, Mixture)> {
    let mut off = Mixture::new_kernel(2, 1, 1)?;
    for _ in 0..8 {
        let li = rng.uniform(300.0, 600.0);
        let (so, si) = (rng.uniform(5.0, 60.0), rng.uniform(5.0, 60.0));
        let c = rng.uniform(-0.6, 0.6) * so * si;
        off.push(&[rng.uniform(-0.05, 0.3)], &[li + rng.uniform(20.0, 150.0), li], &[so * so, c, c, si * si])?;
    }
    let spectrum = |rng: &mut Rng, n: usize, s: (f64, f64), w: (f64, f64)| -> Result<Mixture> {
        let mut m = Mixture::new(1, 1)?;
        for _ in 0..n {
            let sigma = rng.uniform(s.0, s.1);
            m.push(&[rng.uniform(w.0, w.1)], &[rng.uniform(300.0, 830.0)], &[sigma * sigma])?;
        }
        Ok(m)
    };
    let diag = spectrum(rng, 6, (20.0, 80.0), (-0.1, 1.0))?;
    let input = spectrum(rng, 4, (1.0, 80.0), (0.1, 1.0))?;
    Ok((off, diag, input))
}

/// A random SPD matrix (row-major `d×d`): `s · L Lᵀ` with `L` lower-triangular (diagonal in
/// `[0.8, 1]`, off-diagonal in `[−¼, ¼]`) and one scale `s ∈ [lo, hi)` for the whole matrix.
pub fn random_spd(rng: &mut Rng, d: usize, lo: f64, hi: f64) -> Vec<f64> {
    let mut l = vec![0.0; d * d];
    for i in 0..d {
        for j in 0..=i {
            l[i * d + j] = if i == j { rng.uniform(0.8, 1.0) } else { rng.uniform(-0.25, 0.25) };
        }
    }
    let scale = rng.uniform(lo, hi);
    (0..d * d).map(|e| scale * (0..d).map(|k| l[(e / d) * d + k] * l[(e % d) * d + k]).sum::<f64>()).collect()
}

/// A random mixture of `n` lobes for tests: weights in `[−½, 3/2)` per channel (so signs mix),
/// means in `[−1, 1]^dim`, covariances from [`random_spd`] with scales in `[lo, hi)`.
pub fn random_mixture(rng: &mut Rng, n: usize, dim: usize, channels: usize, lo: f64, hi: f64) -> Result<Mixture> {
    let mut m = Mixture::new(dim, channels)?;
    for _ in 0..n {
        let w: Vec<f64> = (0..channels).map(|_| rng.uniform(-0.5, 1.5)).collect();
        let mean: Vec<f64> = (0..dim).map(|_| rng.uniform(-1.0, 1.0)).collect();
        m.push(&w, &mean, &random_spd(rng, dim, lo, hi))?;
    }
    Ok(m)
}

/// A random kernel (a [`random_mixture`] with covariance scales in `[¼, 0.6)`) whose first `nx`
/// of `nx + ny` coordinates are the output.
pub fn random_kernel(rng: &mut Rng, n: usize, nx: usize, ny: usize, channels: usize) -> Result<Mixture> {
    let mut m = random_mixture(rng, n, nx + ny, channels, 0.25, 0.6)?;
    m.set_out_dim(Some(nx))?;
    Ok(m)
}
