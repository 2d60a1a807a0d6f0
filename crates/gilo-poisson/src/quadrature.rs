//! Adaptive Gauss–Legendre quadrature on an interval.
//!
//! Each panel `[a, b]` is integrated with the n-point rule `∫ f ≈ (b − a)/2 Σ_i w_i f(m + h x_i)`
//! and with the same rule on both halves; a panel is accepted when the two estimates agree to
//! its share of the tolerance, else it is bisected (up to a depth limit).

use std::sync::OnceLock;

/// Nodes per panel.
const NODES: usize = 10;

/// The `NODES`-point Gauss–Legendre rule on `[−1, 1]`, computed once.
fn rule() -> &'static [(f64, f64)] {
    static RULE: OnceLock<Vec<(f64, f64)>> = OnceLock::new();
    RULE.get_or_init(|| gilo_core::quadrature::gauss_legendre(NODES))
}

fn panel(f: &mut impl FnMut(f64) -> f64, a: f64, b: f64) -> f64 {
    let (m, h) = (0.5 * (a + b), 0.5 * (b - a));
    h * rule().iter().map(|&(x, w)| w * f(m + h * x)).sum::<f64>()
}

fn refine(f: &mut impl FnMut(f64) -> f64, a: f64, b: f64, whole: f64, tol: f64, depth: u32) -> f64 {
    let m = 0.5 * (a + b);
    let (l, r) = (panel(f, a, m), panel(f, m, b));
    if depth == 0 || (l + r - whole).abs() <= tol {
        return l + r;
    }
    refine(f, a, m, l, 0.5 * tol, depth - 1) + refine(f, m, b, r, 0.5 * tol, depth - 1)
}

/// `∫_a^b f` over `panels` equal initial panels, each refined adaptively to an absolute
/// tolerance of `tol/panels` (bisection depth at most 40).
pub(crate) fn integrate(mut f: impl FnMut(f64) -> f64, a: f64, b: f64, panels: usize, tol: f64) -> f64 {
    let n = panels.max(1);
    let h = (b - a) / n as f64;
    (0..n)
        .map(|k| {
            let (lo, hi) = (a + k as f64 * h, a + (k + 1) as f64 * h);
            let whole = panel(&mut f, lo, hi);
            refine(&mut f, lo, hi, whole, tol / n as f64, 40)
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rule_is_exact_for_polynomials_and_smooth_functions() {
        let s: f64 = rule().iter().map(|&(_, w)| w).sum();
        assert!((s - 2.0).abs() < 1e-14);
        let p = integrate(|x| x.powi(19) + 3.0 * x * x, -1.0, 1.0, 1, 1e-14);
        assert!((p - 2.0).abs() < 1e-13, "{p}");
        let e = integrate(f64::exp, 0.0, 1.0, 2, 1e-13);
        assert!((e - (1f64.exp() - 1.0)).abs() < 1e-13);
    }

    #[test]
    fn adaptive_handles_a_step() {
        let v = integrate(|x| if x < 0.3 { 1.0 } else { 0.0 }, 0.0, 1.0, 4, 1e-9);
        assert!((v - 0.3).abs() < 1e-8, "{v}");
    }
}
