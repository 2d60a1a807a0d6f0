//! Per-lobe truncation radius from a tolerance, with its error bound (MATH.md §8).
//!
//! For a 2D Gaussian the Mahalanobis radius² `Q = (p−μ)ᵀΣ⁻¹(p−μ)` is χ²₂-distributed, so
//! `P(Q > q) = e^{−q/2}`: the mass of lobe `w·N` outside radius `r` is exactly `|w|·e^{−r²/2}`.
//!
//! Each lobe is multiplied by a C¹ taper `s(q)` that is 1 for `q ≤ q_in`, falls as a smoothstep
//! over `q ∈ [q_in, q_cut]` and is 0 beyond, with `q_in = 2 ln(1/τ)` and
//! `q_cut = q_in + `[`TAPER_WIDTH`]. The taper keeps the image a C¹ function of every lobe
//! parameter (so finite differences and optimisers see no jumps at the edge) and removes only
//! mass that lies beyond `q_in`, hence
//!
//! * **L1 bound:** `∫|f − f_τ| ≤ τ · Σ_k |w_k|` per channel; the exact dropped fraction of each
//!   lobe is [`Cutoff::dropped_fraction`] (between `τ·e^{−1/2}` and `τ`);
//! * **pointwise bound:** at every point `|f − f_τ| ≤ Σ_k |w_k| N_k(p)·[q_k(p) > q_in]`
//!   `≤ τ · Σ_k |w_k| / (2π √det Σ_k)`.

use gilo_core::{GiloError, Result};

/// Width of the taper band in units of `q` (Mahalanobis radius squared).
pub const TAPER_WIDTH: f64 = 1.0;

/// Default tolerance τ: each lobe loses at most a fraction 1e-4 of its mass.
pub const DEFAULT_TOLERANCE: f64 = 1e-4;

/// The truncation of every lobe: taper start `q_in = 2 ln(1/τ)` and support end `q_cut`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cutoff {
    /// The tolerance τ it was built from.
    pub tolerance: f64,
    /// Where the taper starts, `q_in = 2 ln(1/τ)`.
    pub q_in: f64,
    /// Where the support ends, `q_cut = q_in + TAPER_WIDTH`.
    pub q_cut: f64,
}

impl Cutoff {
    /// The cutoff for a relative mass tolerance τ ∈ (0, 1): `q_in = 2 ln(1/τ)`.
    pub fn from_tolerance(tolerance: f64) -> Result<Self> {
        if !(tolerance > 0.0 && tolerance < 1.0) {
            return Err(GiloError::InvalidArgument(format!("tolerance must be in (0, 1), got {tolerance}")));
        }
        let q_in = -2.0 * tolerance.ln();
        Ok(Self { tolerance, q_in, q_cut: q_in + TAPER_WIDTH })
    }

    /// The taper `s(q)`: 1 below `q_in`, `t²(3 − 2t)` with `t = (q_cut − q)/(q_cut − q_in)`
    /// inside the band, 0 beyond `q_cut` (f64 reference of the f32 kernel).
    pub fn taper(&self, q: f64) -> f64 {
        let t = ((self.q_cut - q) / (self.q_cut - self.q_in)).clamp(0.0, 1.0);
        t * t * (3.0 - 2.0 * t)
    }

    /// Exact fraction of each lobe's mass removed by the taper:
    /// `∫₀^∞ (1 − s(q)) ½e^{−q/2} dq` (≤ τ), by composite Simpson over the band.
    pub fn dropped_fraction(&self) -> f64 {
        // Beyond q_cut everything is dropped: e^{−q_cut/2}. In the band, integrate (1−s)·½e^{−q/2}.
        let n = 2000;
        let h = (self.q_cut - self.q_in) / n as f64;
        let f = |q: f64| (1.0 - self.taper(q)) * 0.5 * (-0.5 * q).exp();
        let mut s = f(self.q_in) + f(self.q_cut);
        for i in 1..n {
            let q = self.q_in + i as f64 * h;
            s += if i % 2 == 1 { 4.0 } else { 2.0 } * f(q);
        }
        s * h / 3.0 + (-0.5 * self.q_cut).exp()
    }
}

impl Default for Cutoff {
    fn default() -> Self {
        let q_in = -2.0 * DEFAULT_TOLERANCE.ln();
        Self { tolerance: DEFAULT_TOLERANCE, q_in, q_cut: q_in + TAPER_WIDTH }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dropped_fraction_is_within_bound() {
        for tol in [1e-2, 1e-4, 1e-6] {
            let c = Cutoff::from_tolerance(tol).unwrap();
            let d = c.dropped_fraction();
            assert!(d <= tol && d >= tol * (-0.5f64).exp(), "tol {tol}: {d}");
        }
        assert!(Cutoff::from_tolerance(0.0).is_err());
        assert!(Cutoff::from_tolerance(1.0).is_err());
        assert!(Cutoff::from_tolerance(f64::NAN).is_err());
    }
}
