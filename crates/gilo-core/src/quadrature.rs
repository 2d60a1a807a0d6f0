//! Gauss–Legendre quadrature rules.

/// `P_n(x)` and `P_n'(x)` by the three-term recurrence (`|x| < 1`).
fn legendre(n: usize, x: f64) -> (f64, f64) {
    let (mut p0, mut p1) = (1.0, x);
    for k in 2..=n {
        let p2 = ((2 * k - 1) as f64 * x * p1 - (k - 1) as f64 * p0) / k as f64;
        p0 = p1;
        p1 = p2;
    }
    (p1, n as f64 * (x * p1 - p0) / (x * x - 1.0))
}

/// The `n`-point Gauss–Legendre rule on `[−1, 1]` as `(node, weight)` pairs, largest node first.
/// The nodes are the roots of `P_n`, found by Newton's method from `cos(π(i + ¾)/(n + ½))`; the
/// weights are `2 / ((1 − x²) P_n'(x)²)`. `n = 0` gives an empty rule.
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rules_integrate_polynomials_exactly() {
        for n in 1..=12 {
            let rule = gauss_legendre(n);
            assert_eq!(rule.len(), n);
            for degree in 0..2 * n {
                let got: f64 = rule.iter().map(|(x, w)| w * x.powi(degree as i32)).sum();
                let exact = if degree % 2 == 0 { 2.0 / (degree + 1) as f64 } else { 0.0 };
                assert!((got - exact).abs() < 1e-13, "n={n} degree={degree}: {got} vs {exact}");
            }
        }
        assert!(gauss_legendre(0).is_empty());
    }
}
