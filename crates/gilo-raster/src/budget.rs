//! A global error budget for a render: per-lobe cutoffs from one L1 tolerance for the whole image.
//!
//! With a uniform tolerance τ (see [`crate::cutoff`]) every lobe keeps its full footprint, even
//! a lobe whose whole mass is far below what anybody could see. The budget instead asks only that
//! per channel `c`
//!
//! ```text
//! ∫ |f − f_ε| ≤ ε · S_c,      S_c = Σ_k |w_kc|,
//! ```
//!
//! and chooses a tolerance τ_k per lobe that meets it. With `m_k = max_c |w_kc| / S_c` (so that
//! `Σ_k |w_kc| τ_k ≤ S_c Σ_k m_k τ_k` in every channel) the bound holds whenever
//! `Σ_k m_k τ_k ≤ ε`, because a lobe cut at τ_k loses at most τ_k of its mass and a dropped lobe
//! (τ_k = 1) loses all of it.
//!
//! **Allocation.** A lobe's footprint is its support ellipse, `π q_cut √det Σ_px` pixels with
//! `q_cut ≈ 2 ln(1/τ_k)`, so the work is `Σ_k a_k ln(1/τ_k)` with `a_k` its pixel area (capped at
//! the frame's). Minimising it subject to `Σ_k m_k τ_k = ε` (Lagrange) gives
//! `τ_k = t · a_k / m_k` for one scalar `t`: wide, light lobes are cut hard, heavy, small ones
//! are kept almost exactly. A lobe whose share reaches 1 (`t ≥ m_k / a_k`) is dropped and charged
//! its whole `m_k`. The charge `C(t) = Σ_k min(t a_k, m_k)` is continuous and increasing, so `t`
//! solving `C(t) = ε` is found exactly by sorting the lobes by `m_k / a_k` (O(N log N)).
//!
//! Tolerances are kept in `[MIN_TOLERANCE, 1)`: a heavy lobe never gets a support beyond
//! `q ≈ 2 ln(1/MIN_TOLERANCE) ≈ 32` (what f32 can still resolve). Raising a τ_k to the floor adds
//! at most `MIN_TOLERANCE · m_k` to the charge, so `MIN_TOLERANCE · Σ_k m_k` is set aside first and
//! `t` solves `C(t) = ε − MIN_TOLERANCE Σ_k m_k`; the bound then holds exactly.
//!
//! The bound is on the continuous integral and relative to the whole mixture's `Σ|w|` (lobes off
//! the frame included). A point-sampled image of lobes narrower than a pixel can differ from it
//! by more; use the pixel filter when that matters.

use crate::cutoff::Cutoff;
use crate::lobe::{effective_cov, pixel_cov};
use gilo_core::{GiloError, Mixture, Result};
use gilo_image::{Filter, Frame};

/// Smallest per-lobe tolerance the budget hands out (support radius² ≈ 33).
pub const MIN_TOLERANCE: f64 = 1e-7;

/// How every lobe of a render is truncated.
#[derive(Debug, Clone, PartialEq)]
pub enum Truncation {
    /// The same cutoff for every lobe (the per-lobe tolerance τ of [`crate::cutoff`]).
    Uniform(Cutoff),
    /// One cutoff per lobe from a global budget; `None` drops the lobe.
    PerLobe(Vec<Option<Cutoff>>),
}

impl Truncation {
    /// The cutoff of lobe `i`, or `None` when the budget drops it.
    pub fn cutoff(&self, i: usize) -> Option<&Cutoff> {
        match self {
            Truncation::Uniform(c) => Some(c),
            Truncation::PerLobe(v) => v[i].as_ref(),
        }
    }

    /// The bound this truncation guarantees on `∫|f − f_τ| / Σ_k|w_kc|` in every channel, for
    /// `mixture`: `τ` when uniform, `Σ_k m_k τ_k` (≤ ε) under a budget.
    pub fn relative_l1_bound(&self, mixture: &Mixture) -> f64 {
        match self {
            Truncation::Uniform(c) => c.tolerance,
            Truncation::PerLobe(v) => {
                let m = normalised_weights(mixture);
                v.iter().zip(&m).map(|(c, m)| m * c.map_or(1.0, |c| c.tolerance)).sum()
            }
        }
    }
}

/// `m_k = max_c |w_kc| / S_c` with `S_c = Σ_k |w_kc|` (channels with `S_c = 0` are ignored).
fn normalised_weights(mixture: &Mixture) -> Vec<f64> {
    let sums = mixture.abs_mass();
    mixture
        .lobes()
        .map(|l| l.weight.iter().zip(&sums).filter(|(_, s)| **s > 0.0).map(|(w, s)| w.abs() / s).fold(0.0, f64::max))
        .collect()
}

/// Rejects a budget outside (0, 1).
pub fn check_budget(budget: f64) -> Result<()> {
    if budget > 0.0 && budget < 1.0 {
        Ok(())
    } else {
        Err(GiloError::InvalidArgument(format!("error budget must be in (0, 1), got {budget}")))
    }
}

/// Per-lobe cutoffs meeting the relative L1 budget `ε ∈ (0, 1)` on `frame` (module docs).
///
/// The mixture must be 2D with finite weights. A lobe with a bad mean or covariance is still
/// rejected by preparation, kept or dropped alike ([`crate::lobe::prepare`]).
pub fn allocate(mixture: &Mixture, frame: &Frame, filter: Filter, budget: f64) -> Result<Truncation> {
    check_budget(budget)?;
    crate::lobe::check_mixture(mixture, None)?;
    if let Some(i) = mixture.lobes().position(|l| l.weight.iter().any(|w| !w.is_finite())) {
        return Err(GiloError::NonFinite(format!("lobe {i}: weight is not finite")));
    }
    let m = normalised_weights(mixture);
    let frame_area = frame.pixels() as f64;
    let area: Vec<f64> = mixture
        .lobes()
        .map(|l| match pixel_cov(effective_cov(l.cov, frame, filter), frame) {
            Ok(pc) => {
                let det = pc.cov[0] * pc.cov[2] - pc.cov[1] * pc.cov[1];
                (std::f64::consts::PI * det.max(0.0).sqrt()).clamp(1.0, frame_area.max(1.0))
            }
            Err(_) => 1.0,
        })
        .collect();
    let reserve = MIN_TOLERANCE * m.iter().sum::<f64>();
    if budget <= 2.0 * reserve {
        return Err(GiloError::InvalidArgument(format!(
            "error budget {budget} is below what f32 splatting resolves for {} lobes (at least {:.1e})",
            m.len(),
            2.0 * reserve
        )));
    }
    let t = solve_share(&m, &area, budget - reserve);
    let cutoffs = m
        .iter()
        .zip(&area)
        .map(|(&m, &a)| {
            if m <= 0.0 || t * a >= m {
                return Ok(None);
            }
            Cutoff::from_tolerance((t * a / m).max(MIN_TOLERANCE)).map(Some)
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(Truncation::PerLobe(cutoffs))
}

/// The scalar `t` with `Σ_k min(t a_k, m_k) = ε` (or the largest `t` when even dropping every
/// lobe fits the budget, which cannot happen for `ε < 1` and a non-empty mixture).
fn solve_share(m: &[f64], area: &[f64], budget: f64) -> f64 {
    // Lobe k is dropped once t ≥ r_k = m_k / a_k. Walk the thresholds upwards; between them
    // C(t) = t · (area of lobes still kept) + (mass of lobes dropped).
    let mut order: Vec<usize> = (0..m.len()).collect();
    let ratio = |k: usize| m[k] / area[k];
    order.sort_by(|&a, &b| ratio(a).total_cmp(&ratio(b)).then(a.cmp(&b)));
    let mut kept_area: f64 = area.iter().sum();
    let mut dropped_mass = 0.0;
    for &k in &order {
        let r = ratio(k);
        // C at t = r, before lobe k is counted as dropped (continuity: t·a_k = m_k there).
        if r * kept_area + dropped_mass >= budget {
            return if kept_area > 0.0 { (budget - dropped_mass) / kept_area } else { r };
        }
        kept_area -= area[k];
        dropped_mass += m[k];
    }
    f64::INFINITY
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame() -> Frame {
        Frame::new(64, 64, [0.0, 0.0, 1.0, 1.0]).unwrap()
    }

    fn mixture(weights: &[f64], sigma: &[f64]) -> Mixture {
        let mut m = Mixture::new(2, 1).unwrap();
        for (i, (&w, &s)) in weights.iter().zip(sigma).enumerate() {
            let x = 0.1 + 0.8 * i as f64 / weights.len() as f64;
            m.push(&[w], &[x, 0.5], &[s * s, 0.0, 0.0, s * s]).unwrap();
        }
        m
    }

    #[test]
    fn the_budget_is_spent_exactly_and_light_lobes_go_first() {
        let w = [1.0, 0.5, 1e-3, 1e-4, -2e-5, 1e-6];
        let s = [0.01, 0.02, 0.2, 0.1, 0.05, 0.3];
        let m = mixture(&w, &s);
        for eps in [1e-2, 1e-3, 1e-4] {
            let tr = allocate(&m, &frame(), Filter::Point, eps).unwrap();
            let bound = tr.relative_l1_bound(&m);
            assert!(bound <= eps && bound >= eps * (1.0 - 1e-3), "ε {eps}: charged {bound}");
            let Truncation::PerLobe(c) = &tr else { panic!("budget gives per-lobe cutoffs") };
            // The lightest lobe is dropped at every budget here, the heaviest never.
            assert!(c[5].is_none() && c[0].is_some(), "ε {eps}: {c:?}");
            // Heavier (per unit area) lobes get tighter tolerances.
            assert!(c[0].unwrap().tolerance < c[1].unwrap().tolerance);
        }
    }

    #[test]
    fn bad_budgets_and_empty_mixtures() {
        let m = mixture(&[1.0], &[0.1]);
        for eps in [0.0, 1.0, -1.0, f64::NAN] {
            assert!(allocate(&m, &frame(), Filter::Point, eps).is_err(), "{eps}");
        }
        let empty = Mixture::new(2, 1).unwrap();
        let tr = allocate(&empty, &frame(), Filter::Point, 1e-3).unwrap();
        assert_eq!(tr, Truncation::PerLobe(vec![]));
        // All-zero weights: nothing to keep, nothing charged.
        let zero = mixture(&[0.0, 0.0], &[0.1, 0.1]);
        let tr = allocate(&zero, &frame(), Filter::Point, 1e-3).unwrap();
        assert_eq!(tr, Truncation::PerLobe(vec![None, None]));
        assert_eq!(tr.relative_l1_bound(&zero), 0.0);
    }

    #[test]
    fn tolerances_never_go_below_the_floor() {
        // One heavy point-like lobe among a thousand light frame-wide ones: its unclamped share
        // t·a/m is far below the floor (the wide lobes take almost all of t's budget).
        let mut w = vec![1.0];
        let mut s = vec![1e-3];
        w.extend(std::iter::repeat_n(1e-3, 1000));
        s.extend(std::iter::repeat_n(1.0, 1000));
        let m = mixture(&w, &s);
        let tr = allocate(&m, &frame(), Filter::Point, 1e-4).unwrap();
        assert_eq!(tr.cutoff(0).unwrap().tolerance, MIN_TOLERANCE);
        // The floor's extra charge was set aside, so the bound still holds.
        assert!(tr.relative_l1_bound(&m) <= 1e-4 * (1.0 + 1e-12), "{}", tr.relative_l1_bound(&m));
        // A budget below what the floor costs is refused.
        assert!(allocate(&m, &frame(), Filter::Point, 1e-8).is_err());
    }

    #[test]
    fn non_finite_weights_and_other_dimensions_are_errors() {
        for bad in [f64::NAN, f64::INFINITY] {
            let m = mixture(&[1.0, bad], &[0.1, 0.1]);
            let err = allocate(&m, &frame(), Filter::Point, 1e-3).unwrap_err().to_string();
            assert!(err.contains("lobe 1"), "{err}");
        }
        let mut one_d = Mixture::new(1, 1).unwrap();
        one_d.push(&[1.0], &[0.5], &[0.01]).unwrap();
        assert!(allocate(&one_d, &frame(), Filter::Point, 1e-3).is_err());
    }
}
