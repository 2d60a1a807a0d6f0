//! Stochastic summation (the paper's Eq. 20): unbiasedness within 4 sample standard errors over
//! 10⁵ draws of N = 4 lobes, the drawn lobes being exact lobes reweighted by `U_k / (N p(k))`,
//! empty and degenerate cases, and determinism.

mod common;
use common::*;
use gilo_core::hybrid::HybridOperator;
use gilo_core::stochastic::{sample_apply, sample_compose, sample_hybrid_apply, sample_hybrid_compose};
use gilo_core::{CullPolicy, Mixture, ops};

const DRAWS: usize = 100_000;
const N: usize = 4;

/// Runs `draw` DRAWS times and checks that the mean of each functional value is within 4 sample
/// standard errors of `exact`. The draws run on a one-thread pool: the functionals are tiny, and
/// waking worker threads for each would cost more than computing them.
fn check_unbiased(what: &str, exact: &[f64], seed: u64, mut draw: impl FnMut(&mut Rng) -> Vec<f64> + Send) {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let (sum, sum2) = pool.install(|| {
        let mut rng = Rng::new(seed);
        let (mut sum, mut sum2) = (vec![0.0; exact.len()], vec![0.0; exact.len()]);
        for _ in 0..DRAWS {
            let v = draw(&mut rng);
            for ((s, s2), x) in sum.iter_mut().zip(&mut sum2).zip(&v) {
                *s += x;
                *s2 += x * x;
            }
        }
        (sum, sum2)
    });
    let d = DRAWS as f64;
    for (k, ((s, s2), e)) in sum.iter().zip(&sum2).zip(exact).enumerate() {
        let mean = s / d;
        let se = ((s2 / d - mean * mean).max(0.0) * d / (d - 1.0) / d).sqrt();
        assert!(se > 0.0, "{what}[{k}]: no variance, the functional is not exercised");
        assert!((mean - e).abs() <= 4.0 * se, "{what}[{k}]: mean {mean} vs exact {e}, standard error {se}");
    }
}

/// A 1-d spectrum's linear functionals: `∫ x̄ u` (3 values) and `u` at three wavelengths.
fn spectrum_functional(cmf: &Mixture, u: &Mixture) -> Vec<f64> {
    let mut v = ops::inner_product(cmf, u).unwrap();
    v.extend(sampled(u, &[450.0, 555.0, 610.0], u.channels()));
    v
}

/// A kernel's linear functionals: its value at three `(λo, λi)` points and `⟨w, K g⟩`.
fn kernel_functional(k: &Mixture, w: &Mixture, g: &Mixture) -> Vec<f64> {
    let mut v: Vec<f64> =
        [[480.0, 420.0], [560.0, 450.0], [620.0, 500.0]].iter().flat_map(|p| k.eval(p).unwrap()).collect();
    v.extend(ops::inner_product(w, &ops::apply(k, g, &CullPolicy::NONE).unwrap().0).unwrap());
    v
}

fn setup() -> (HybridOperator, HybridOperator, Mixture, Mixture) {
    let mut rng = Rng::new(41);
    let a = operator(&mut rng, 5, 3, (1, 3));
    let b = operator(&mut rng, 4, 3, (1, 1));
    let (g, w) = (input(&mut rng, 3, 1), input(&mut rng, 2, 1));
    (a, b, g, w)
}

#[test]
fn sample_apply_is_unbiased() {
    let (a, _, g, _) = setup();
    let cmf = cmf();
    let exact = spectrum_functional(&cmf, &ops::apply(a.off(), &g, &CullPolicy::NONE).unwrap().0);
    check_unbiased("sample_apply", &exact, 1, |rng| {
        let u = sample_apply(a.off(), &g, N, rng).unwrap();
        assert_eq!(u.len(), N);
        spectrum_functional(&cmf, &u)
    });
}

#[test]
fn sample_compose_is_unbiased() {
    let (a, b, g, w) = setup();
    let exact = kernel_functional(&ops::compose(a.off(), b.off(), &CullPolicy::NONE).unwrap().0, &w, &g);
    check_unbiased("sample_compose", &exact, 2, |rng| {
        let k = sample_compose(a.off(), b.off(), N, rng).unwrap();
        assert_eq!((k.len(), k.dim(), k.out_dim()), (N, 2, Some(1)));
        kernel_functional(&k, &w, &g)
    });
}

#[test]
fn sample_hybrid_apply_is_unbiased() {
    let (a, _, g, _) = setup();
    let cmf = cmf();
    let exact = spectrum_functional(&cmf, &a.apply(&g).unwrap());
    check_unbiased("sample_hybrid_apply", &exact, 3, |rng| {
        let u = sample_hybrid_apply(&a, &g, N, rng).unwrap();
        assert_eq!((u.len(), u.channels()), (N, 3));
        spectrum_functional(&cmf, &u)
    });
}

#[test]
fn sample_hybrid_compose_is_unbiased() {
    let (a, b, g, _) = setup();
    let cmf = cmf();
    let functional = |c: &HybridOperator| {
        let mut v = spectrum_functional(&cmf, &c.apply(&g).unwrap());
        v.extend(c.off().eval(&[560.0, 450.0]).unwrap());
        v.extend(sampled(c.diag(), &[450.0, 600.0], c.diag().channels()));
        v
    };
    let exact = functional(&a.compose(&b).unwrap());
    check_unbiased("sample_hybrid_compose", &exact, 4, |rng| {
        let c = sample_hybrid_compose(&a, &b, N, rng).unwrap();
        assert_eq!(c.off().len() + c.diag().len(), N);
        functional(&c)
    });
}

/// The lobes of `exact` with their weights' Σ_c |U_c|, keyed by the bits of mean and covariance.
fn by_moments(exact: &[&Mixture]) -> (std::collections::HashMap<Vec<u64>, Vec<f64>>, f64) {
    let mut map = std::collections::HashMap::new();
    let mut total = 0.0;
    for m in exact {
        for l in m.lobes() {
            total += l.weight.iter().map(|w| w.abs()).sum::<f64>();
            map.insert(l.mean.iter().chain(l.cov).map(|v| v.to_bits()).collect(), l.weight.to_vec());
        }
    }
    (map, total)
}

fn assert_reweighted(drawn: &Mixture, n: usize, exact: &std::collections::HashMap<Vec<u64>, Vec<f64>>, total: f64) {
    for l in drawn.lobes() {
        let key: Vec<u64> = l.mean.iter().chain(l.cov).map(|v| v.to_bits()).collect();
        let u = exact.get(&key).expect("every drawn lobe is an exact lobe");
        let a: f64 = u.iter().map(|w| w.abs()).sum();
        for (w, u) in l.weight.iter().zip(u) {
            let expected = u / a * total / n as f64;
            assert!((w - expected).abs() <= 1e-14 * expected.abs(), "{w} vs {expected}");
        }
    }
}

#[test]
fn drawn_lobes_are_exact_lobes_weighted_by_u_over_n_p() {
    let (a, b, g, _) = setup();
    let mut rng = Rng::new(5);
    let exact = ops::apply(a.off(), &g, &CullPolicy::NONE).unwrap().0;
    let (map, total) = by_moments(&[&exact]);
    let drawn = sample_apply(a.off(), &g, 16, &mut rng).unwrap();
    assert_reweighted(&drawn, 16, &map, total);
    assert!(drawn.weights().iter().any(|&w| w < 0.0) && drawn.weights().iter().any(|&w| w > 0.0), "mixed signs");

    let exact = a.apply(&g).unwrap();
    let (map, total) = by_moments(&[&exact]);
    assert_reweighted(&sample_hybrid_apply(&a, &g, 16, &mut rng).unwrap(), 16, &map, total);

    // All four families share one reservoir; diagonal-family draws land in the diagonal.
    let exact = a.compose(&b).unwrap();
    let (map, total) = by_moments(&[exact.off(), exact.diag()]);
    let mut saw_diag = false;
    for _ in 0..20 {
        let c = sample_hybrid_compose(&a, &b, 16, &mut rng).unwrap();
        assert_eq!((c.off().channels(), c.diag().channels()), (exact.off().channels(), exact.diag().channels()));
        assert_reweighted(c.off(), 16, &map, total);
        assert_reweighted(c.diag(), 16, &map, total);
        saw_diag |= !c.diag().is_empty();
    }
    assert!(saw_diag);
}

#[test]
fn zero_mass_and_zero_draws_give_empty_results() {
    let mut rng = Rng::new(6);
    let mut k = Mixture::new_kernel(2, 1, 1).unwrap();
    k.push(&[1.0], &[320.0, 300.0], &[1.0, 0.0, 0.0, 1.0]).unwrap();
    let mut g = Mixture::new(1, 1).unwrap();
    g.push(&[1.0], &[830.0], &[1.0]).unwrap();
    assert!(sample_apply(&k, &g, N, &mut rng).unwrap().is_empty(), "distant pairs have mass exactly 0");
    let (a, b, g, _) = setup();
    assert!(sample_apply(a.off(), &g, 0, &mut rng).unwrap().is_empty());
    assert!(sample_apply(a.off(), &Mixture::new(1, 1).unwrap(), N, &mut rng).unwrap().is_empty());
    let zero = HybridOperator::empty(1).unwrap();
    assert!(sample_hybrid_apply(&zero, &g, N, &mut rng).unwrap().is_empty());
    let c = sample_hybrid_compose(&zero, &b, N, &mut rng).unwrap();
    assert!(c.off().is_empty() && c.diag().is_empty());
    // Shape errors are the exact operations' errors.
    assert!(sample_apply(a.off(), a.off(), N, &mut rng).is_err());
    assert!(sample_compose(a.off(), &g, N, &mut rng).is_err());
}

#[test]
fn same_seed_gives_the_same_bits() {
    let (a, b, g, _) = setup();
    let bits =
        |m: &Mixture| m.weights().iter().chain(m.means()).chain(m.covs()).map(|v| v.to_bits()).collect::<Vec<_>>();
    let run = |seed| {
        let mut rng = Rng::new(seed);
        let u = sample_hybrid_apply(&a, &g, 8, &mut rng).unwrap();
        let k = sample_compose(a.off(), b.off(), 8, &mut rng).unwrap();
        let c = sample_hybrid_compose(&a, &b, 8, &mut rng).unwrap();
        [bits(&u), bits(&k), bits(c.off()), bits(c.diag())]
    };
    assert_eq!(run(9), run(9));
    assert_ne!(run(9), run(10));
}
