//! Hero-wavelength spectral sampling with fluorescence (Wilkie et al. 2014, Mojzík et al.
//! 2018), with the fitted Gaussian-mixture materials of Hua et al. 2023: the baseline.
//!
//! Four wavelengths `λ_j` per path ([`super::wavelengths`]), camera weights
//! `c_j = x̄(λ_j) / (4 p(λ_j))`, throughputs `t_j`; a light connection adds `Σ_j c_j t_j g(λ_j)`.
//! At a plain vertex `t_j *= r(λ_j)`. At a fluorescent vertex, with the hero `λ₀`:
//!
//! - reflect with probability `P = r̄ / (r̄ + A)`, `r̄` the mean of `r(λ_j)` over the live
//!   wavelengths and `A = Σ_k |b_k|` the total absolute mass of the conditional `K_off(λ₀, ·)`
//!   ([`Material::excitation_at`]): `t_j *= r(λ_j) / P`;
//! - else re-radiate: the secondary wavelengths are terminated as pbrt-v4's
//!   `TerminateSecondary` does (`c₀ *= 4`, the others dropped), the excitation `λi` is drawn
//!   from `q(λi) = Σ |b_k| N_k(λi) / A`, and `t₀ *= K_off(λ₀, λi) / ((1 − P) q(λi))`, `λ₀ = λi`.
//!
//! Both branches are unbiased whenever `P > 0` wherever some live `r(λ_j) > 0` and `P < 1`
//! wherever `A > 0`, which the choice of `P` guarantees. Taking `r̄` over every live wavelength
//! rather than the hero's alone keeps the secondaries' reflection when `r(λ₀) = 0`.

use super::estimator::PathSpectrum;
use super::material::{Emission, Material, Observer, gauss};
use super::wavelengths::{WAVELENGTHS, sample_four, visible_pdf};
use gilo_core::Result;
use gilo_core::small::Lobe1;
use gilo_core::synthetic::Rng;

/// The HWSS state of one path.
pub struct Hwss<'a> {
    observer: &'a Observer,
    lambda: [f64; WAVELENGTHS],
    throughput: [f64; WAVELENGTHS],
    camera: [[f64; 3]; WAVELENGTHS],
    live: usize,
    conditional: Vec<Lobe1>,
}

impl<'a> Hwss<'a> {
    /// A state over `observer`.
    pub fn new(observer: &'a Observer) -> Self {
        Self {
            observer,
            lambda: [0.0; WAVELENGTHS],
            throughput: [0.0; WAVELENGTHS],
            camera: [[0.0; 3]; WAVELENGTHS],
            live: 0,
            conditional: Vec::new(),
        }
    }

    /// Drops the secondary wavelengths (pbrt-v4's `TerminateSecondary`).
    fn terminate_secondary(&mut self) {
        if self.live > 1 {
            self.camera[0] = self.camera[0].map(|c| c * WAVELENGTHS as f64);
            self.live = 1;
        }
    }
}

/// A standard normal draw (Box–Muller).
fn normal(rng: &mut Rng) -> f64 {
    let (u1, u2) = (rng.uniform(0.0, 1.0), rng.uniform(0.0, 1.0));
    (-2.0 * (1.0 - u1).ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

impl<'a> PathSpectrum<'a> for Hwss<'a> {
    fn begin(&mut self, rng: &mut Rng) {
        self.lambda = sample_four(rng.uniform(0.0, 1.0));
        for j in 0..WAVELENGTHS {
            let w = 1.0 / (WAVELENGTHS as f64 * visible_pdf(self.lambda[j]));
            self.camera[j] = self.observer.at(self.lambda[j]).map(|c| c * w);
        }
        self.throughput = [1.0; WAVELENGTHS];
        self.live = WAVELENGTHS;
    }

    fn push(&mut self, m: &'a Material, rng: &mut Rng) -> Result<bool> {
        let live = self.live;
        let r: [f64; WAVELENGTHS] = std::array::from_fn(|j| if j < live { m.reflectance(self.lambda[j]) } else { 0.0 });
        if !m.fluorescent() {
            (0..live).for_each(|j| self.throughput[j] *= r[j]);
            return Ok(self.throughput[..live].iter().any(|t| *t != 0.0));
        }
        let r_mean = r[..live].iter().map(|v| v.abs()).sum::<f64>() / live as f64;
        m.excitation_at(self.lambda[0], &mut self.conditional);
        let a: f64 = self.conditional.iter().map(|l| l.weight.abs()).sum();
        if !(r_mean + a > 0.0 && (r_mean + a).is_finite()) {
            return Ok(false);
        }
        let p = r_mean / (r_mean + a);
        if rng.uniform(0.0, 1.0) < p {
            (0..live).for_each(|j| self.throughput[j] *= r[j] / p);
            return Ok(true);
        }
        self.terminate_secondary();
        let mut pick = rng.uniform(0.0, a);
        let lobe = *self
            .conditional
            .iter()
            .find(|l| {
                pick -= l.weight.abs();
                pick < 0.0
            })
            .unwrap_or_else(|| self.conditional.last().expect("A > 0 means lobes"));
        let li = lobe.mean + lobe.var.sqrt() * normal(rng);
        let (mut k, mut q) = (0.0, 0.0);
        for l in &self.conditional {
            let g = gauss(li, l.mean, l.var);
            k += l.weight * g;
            q += l.weight.abs() * g;
        }
        // q > 0 wherever λi can be drawn; an underflow of both is a zero-weight draw.
        self.throughput[0] *= if q > 0.0 { k * a / ((1.0 - p) * q) } else { 0.0 };
        self.lambda[0] = li;
        Ok(self.throughput[0] != 0.0)
    }

    fn connect(&mut self, e: &Emission, _: &mut Rng) -> Result<[f64; 3]> {
        let mut xyz = [0.0; 3];
        for j in 0..self.live {
            let v = self.throughput[j] * e.at(self.lambda[j]);
            (0..3).for_each(|c| xyz[c] += self.camera[j][c] * v);
        }
        Ok(xyz)
    }
}
