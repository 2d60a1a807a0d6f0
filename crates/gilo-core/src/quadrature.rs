//! Gauss–Legendre quadrature: the n-point rule, adaptive integration on an interval, and
//! composite tensor-product integration over a box. The one home of the independent
//! references that closed forms are checked against (MATH.md: "checked against quadrature").
//!
//! The n-point rule on `[−1, 1]` has the roots of `P_n` as nodes, found by Newton's method from
//! `cos(π(i + ¾)/(n + ½))`, and weights `w_i = 2/((1 − x_i²) P_n'(x_i)²)`; it integrates
//! polynomials of degree ≤ 2n − 1 exactly.

/// `(P_n(x), P_n'(x))` by the three-term recurrence `k P_k = (2k − 1) x P_{k−1} − (k − 1) P_{k−2}`.
fn legendre(n: usize, x: f64) -> (f64, f64) {
    let (mut p0, mut p1) = (1.0, x);
    for k in 2..=n {
        let p2 = ((2 * k - 1) as f64 * x * p1 - (k - 1) as f64 * p0) / k as f64;
        p0 = p1;
        p1 = p2;
    }
    (p1, n as f64 * (x * p1 - p0) / (x * x - 1.0))
}

/// The n-point Gauss–Legendre rule on `[−1, 1]` as `(node, weight)` pairs (n ≥ 1).
pub fn gauss_legendre(n: usize) -> Vec<(f64, f64)> {
    if n == 1 {
        return vec![(0.0, 2.0)];
    }
    (0..n)
        .map(|i| {
            let mut x = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
            for _ in 0..100 {
                let (p, dp) = legendre(n, x);
                let dx = p / dp;
                x -= dx;
                if dx.abs() < 1e-16 {
                    break;
                }
            }
            let (_, dp) = legendre(n, x);
            (x, 2.0 / ((1.0 - x * x) * dp * dp))
        })
        .collect()
}

/// Nodes per panel of [`integrate_adaptive`].
const ADAPTIVE_NODES: usize = 10;

fn panel(rule: &[(f64, f64)], f: &mut impl FnMut(f64) -> f64, a: f64, b: f64) -> f64 {
    let (m, h) = (0.5 * (a + b), 0.5 * (b - a));
    h * rule.iter().map(|&(x, w)| w * f(m + h * x)).sum::<f64>()
}

fn refine(
    rule: &[(f64, f64)],
    f: &mut impl FnMut(f64) -> f64,
    a: f64,
    b: f64,
    whole: f64,
    tol: f64,
    depth: u32,
) -> f64 {
    let m = 0.5 * (a + b);
    let (l, r) = (panel(rule, f, a, m), panel(rule, f, m, b));
    if depth == 0 || (l + r - whole).abs() <= tol {
        return l + r;
    }
    refine(rule, f, a, m, l, 0.5 * tol, depth - 1) + refine(rule, f, m, b, r, 0.5 * tol, depth - 1)
}

/// `∫_a^b f` over `panels` equal initial panels, each integrated with the 10-point rule and
/// bisected while the whole-panel and two-half estimates differ by more than the panel's share
/// of the absolute tolerance `tol` (depth at most 40).
pub fn integrate_adaptive(mut f: impl FnMut(f64) -> f64, a: f64, b: f64, panels: usize, tol: f64) -> f64 {
    let rule = gauss_legendre(ADAPTIVE_NODES);
    let n = panels.max(1);
    let h = (b - a) / n as f64;
    (0..n)
        .map(|k| {
            let (lo, hi) = (a + k as f64 * h, a + (k + 1) as f64 * h);
            let whole = panel(&rule, &mut f, lo, hi);
            refine(&rule, &mut f, lo, hi, whole, tol / n as f64, 40)
        })
        .sum()
}

/// Composite tensor-product Gauss–Legendre quadrature of `f` over the box `[lo, hi]` (any
/// dimension): `panels` equal panels of `order` nodes per axis, `(panels·order)^d` evaluations.
pub fn integrate_box(f: &mut dyn FnMut(&[f64]) -> f64, lo: &[f64], hi: &[f64], panels: usize, order: usize) -> f64 {
    let rule = gauss_legendre(order);
    let axes: Vec<Vec<(f64, f64)>> = lo
        .iter()
        .zip(hi)
        .map(|(&l, &u)| {
            let h = (u - l) / panels as f64;
            (0..panels)
                .flat_map(|p| {
                    let c = l + (p as f64 + 0.5) * h;
                    rule.iter().map(move |&(x, w)| (c + 0.5 * h * x, 0.5 * h * w))
                })
                .collect()
        })
        .collect();
    let per = panels * order;
    let d = lo.len();
    let mut point = vec![0.0; d];
    let mut sum = 0.0;
    for index in 0..per.pow(d as u32) {
        let (mut r, mut weight) = (index, 1.0);
        for (k, axis) in axes.iter().enumerate() {
            let (x, w) = axis[r % per];
            r /= per;
            point[k] = x;
            weight *= w;
        }
        sum += weight * f(&point);
    }
    sum
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rules_are_exact_for_polynomials_up_to_degree_2n_minus_1() {
        for n in 1..=12 {
            let rule = gauss_legendre(n);
            for degree in 0..2 * n {
                let exact = if degree % 2 == 1 { 0.0 } else { 2.0 / (degree as f64 + 1.0) };
                let got: f64 = rule.iter().map(|&(x, w)| w * x.powi(degree as i32)).sum();
                assert!((got - exact).abs() < 1e-13, "n = {n}, degree {degree}: {got} vs {exact}");
            }
        }
    }

    #[test]
    fn adaptive_and_box_integrals_match_closed_forms() {
        let e = integrate_adaptive(f64::exp, 0.0, 1.0, 2, 1e-13);
        assert!((e - (std::f64::consts::E - 1.0)).abs() < 1e-12, "{e}");
        // A kink the rule cannot see: adaptivity resolves it.
        let k = integrate_adaptive(|x: f64| (x - 0.3).abs(), 0.0, 1.0, 1, 1e-12);
        assert!((k - (0.045 + 0.245)).abs() < 1e-10, "{k}");
        let b = integrate_box(&mut |p: &[f64]| p[0] * p[0] * p[1], &[0.0, 0.0], &[1.0, 2.0], 2, 4);
        assert!((b - 2.0 / 3.0).abs() < 1e-13, "{b}");
    }
}
