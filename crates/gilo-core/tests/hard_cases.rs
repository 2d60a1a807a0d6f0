//! The hard numerical cases of MATH.md §8, checked against 1D quadrature with a per-term
//! integration window: condition numbers near 1e8, scales from 1e-4 to 1e4 in one mixture,
//! near-δ inputs, distant lobes, negative weights, empty mixtures and invalid input.

mod common;
use common::*;
use gilo_core::{CullPolicy, GiloError, Mixture, ops};

const HARD_TOL: f64 = 1e-5;

fn single(w: f64, mean: &[f64], cov: &[f64]) -> Mixture {
    let mut m = Mixture::new(mean.len(), 1).unwrap();
    m.push(&[w], mean, cov).unwrap();
    m
}

/// `Σ_ij ∫ K_i(x, y) g_j(y) dy` for a (1, 1) kernel by 1D Gauss–Legendre over a window of ±14σ
/// around the narrower of the kernel lobe's y|x conditional and the input lobe.
fn apply_reference(kernel: &Mixture, input: &Mixture, x: f64) -> f64 {
    let mut total = 0.0;
    for k in kernel.lobes() {
        let (mx, my) = (k.mean[0], k.mean[1]);
        let (sxx, sxy, syy) = (k.cov[0], k.cov[1], k.cov[3]);
        let (cm, cv) = (my + sxy / sxx * (x - mx), syy - sxy * sxy / sxx);
        let klobe = single(k.weight[0], k.mean, k.cov);
        for g in input.lobes() {
            let (center, var) = if cv < g.cov[0] { (cm, cv) } else { (g.mean[0], g.cov[0]) };
            let h = 14.0 * var.sqrt();
            let globe = single(g.weight[0], g.mean, g.cov);
            let mut f = |y: &[f64]| value(&klobe, &[x, y[0]], 0) * value(&globe, y, 0);
            total += integrate_box(&mut f, &[center - h], &[center + h], 32, 12);
        }
    }
    total
}

/// Per-point relative error where the reference is above `floor` of its maximum.
fn check_apply(kernel: &Mixture, input: &Mixture, xs: &[f64], what: &str) {
    let (u, _) = ops::apply(kernel, input, &CullPolicy::NONE).unwrap();
    assert!(u.weights().iter().chain(u.means()).chain(u.covs()).all(|v| v.is_finite()), "{what}: NaN");
    for &x in xs {
        let (got, want) = (value(&u, &[x], 0), apply_reference(kernel, input, x));
        let err = (got - want).abs() / want.abs().max(1e-300);
        assert!(err <= HARD_TOL, "{what}: x={x}: got {got:e}, quadrature {want:e}, rel {err:e}");
    }
}

#[test]
fn condition_number_1e8() {
    let rho = 1.0 - 5e-9;
    let kernel = {
        let mut k = single(0.8, &[0.1, -0.2], &[1.0, rho, rho, 1.0]);
        k.set_out_dim(Some(1)).unwrap();
        k
    };
    check_apply(&kernel, &single(1.0, &[0.3], &[0.25]), &[-0.5, 0.1, 0.4, 1.0], "cond 2e8, wide input");
    // Slicing it gives a conditional variance of 1 − ρ² ≈ 1e-8: compare with direct evaluation.
    let slice = ops::condition(&kernel, &[0.5]).unwrap();
    let mean = slice.lobe(0).mean[0];
    for dx in [0.0, 5e-5, -1e-4] {
        let (got, want) = (value(&slice, &[mean + dx], 0), value(&kernel, &[mean + dx, 0.5], 0));
        assert!((got - want).abs() <= HARD_TOL * want.abs(), "slice at {dx}: {got:e} vs {want:e}");
    }
}

#[test]
fn scales_from_1e_minus_4_to_1e4_in_one_mixture() {
    let mut kernel = Mixture::new_kernel(2, 1, 1).unwrap();
    kernel.push(&[1.0], &[0.0, 0.0], &[1e-8, 0.5e-8, 0.5e-8, 1e-8]).unwrap();
    kernel.push(&[2.0], &[5.0, 3.0], &[1e8, -0.3e8, -0.3e8, 1e8]).unwrap();
    let mut input = Mixture::new(1, 1).unwrap();
    input.push(&[1.0], &[1e-5], &[1e-8]).unwrap();
    input.push(&[0.5], &[100.0], &[1e6]).unwrap();
    check_apply(&kernel, &input, &[-1e-4, 0.0, 5e-5], "tiny lobe region");
    check_apply(&kernel, &input, &[-2e4, 0.0, 7e3], "huge lobe region");
}

#[test]
fn near_delta_input_matches_conditioning() {
    let mut rng = Rng::new(9);
    let k = random_kernel(&mut rng, 4, 1, 1, 1).unwrap();
    let delta = single(1.0, &[0.2], &[1e-14]);
    let u = ops::apply(&k, &delta, &CullPolicy::NONE).unwrap().0;
    let slice = ops::condition(&k, &[0.2]).unwrap();
    for x in [-1.0, 0.0, 0.7] {
        let (a, b) = (value(&u, &[x], 0), value(&slice, &[x], 0));
        assert!((a - b).abs() <= 1e-9 * b.abs().max(1e-3), "{a} vs {b}");
    }
    check_apply(&k, &single(1.0, &[0.2], &[1e-10]), &[-0.5, 0.3], "near-δ input");
}

#[test]
fn distant_lobes_underflow_to_exact_zero() {
    let mut kernel = single(1.0, &[0.0, 0.0], &[1.0, 0.2, 0.2, 1.0]);
    kernel.set_out_dim(Some(1)).unwrap();
    let far = single(1.0, &[1e6], &[1.0]);
    let (u, stats) = ops::apply(&kernel, &far, &CullPolicy::NONE).unwrap();
    assert_eq!(u.weights(), &[0.0]);
    assert!(u.means().iter().chain(u.covs()).all(|v| v.is_finite()));
    assert_eq!(value(&u, &[0.0], 0), 0.0);
    let culled = ops::apply(&kernel, &far, &CullPolicy { mass_eps: Some(0.0), sigma_k: None }).unwrap();
    assert!(culled.0.is_empty());
    assert_eq!(culled.1.pairs_kept, 0);
    assert_eq!(stats.pairs_total, 1);
    // Composition and inner products of far-apart lobes are exact zeros too.
    let mut k2 = single(1.0, &[1e6, 0.0], &[1.0, 0.0, 0.0, 1.0]);
    k2.set_out_dim(Some(1)).unwrap();
    assert_eq!(ops::compose(&kernel, &k2, &CullPolicy::NONE).unwrap().0.weights(), &[0.0]);
    assert_eq!(ops::inner_product(&far, &single(1.0, &[-1e6], &[1.0])).unwrap(), vec![0.0]);
}

#[test]
fn negative_weights_and_cancellation() {
    let mut kernel = Mixture::new_kernel(2, 1, 1).unwrap();
    kernel.push(&[1.0], &[0.0, 0.0], &[0.5, 0.1, 0.1, 0.4]).unwrap();
    kernel.push(&[-1.0], &[0.1, 0.05], &[0.3, 0.05, 0.05, 0.6]).unwrap();
    let input = single(-2.0, &[0.1], &[0.2]);
    check_apply(&kernel, &input, &[-0.8, -0.1, 0.4, 0.9], "negative weights");
    let (u, _) = ops::apply(&kernel, &input, &CullPolicy::NONE).unwrap();
    // ∫u = ∫ K_y(y) g(y) dy: the output mass through an independent route (marginal, inner).
    let via_marginal = ops::inner_product(&ops::marginal(&kernel, &[1]).unwrap(), &input).unwrap()[0];
    assert!((u.total_mass()[0] - via_marginal).abs() <= 1e-12 * via_marginal.abs());
}

#[test]
fn empty_mixtures_give_empty_results() {
    let mut rng = Rng::new(10);
    let k = random_kernel(&mut rng, 3, 2, 1, 1).unwrap();
    let empty_input = Mixture::new(1, 1).unwrap();
    let empty_kernel = Mixture::new_kernel(3, 2, 1).unwrap();
    let g = random_mixture(&mut rng, 2, 1, 1, 0.2, 0.5).unwrap();
    let none = CullPolicy::NONE;
    assert!(ops::apply(&k, &empty_input, &none).unwrap().0.is_empty());
    let (u, stats) = ops::apply(&empty_kernel, &g, &CullPolicy { mass_eps: Some(1e-6), sigma_k: Some(3.0) }).unwrap();
    assert!(u.is_empty() && stats.pairs_total == 0);
    assert_eq!(u.eval(&[0.0, 0.0]).unwrap(), vec![0.0]);
    assert!(ops::compose(&k, &Mixture::new_kernel(2, 1, 1).unwrap(), &none).unwrap().0.is_empty());
    assert_eq!(ops::inner_product(&empty_input, &g).unwrap(), vec![0.0]);
    assert!(ops::condition(&empty_kernel, &[0.0]).unwrap().is_empty());
    assert!(ops::marginal(&empty_kernel, &[0]).unwrap().is_empty());
}

#[test]
fn invalid_input_is_rejected_with_a_reason() {
    let mut bad = Mixture::new_kernel(2, 1, 1).unwrap();
    bad.push(&[1.0], &[0.0, 0.0], &[1.0, 2.0, 2.0, 1.0]).unwrap();
    let g = single(1.0, &[0.0], &[1.0]);
    match ops::apply(&bad, &g, &CullPolicy::NONE) {
        Err(GiloError::NotSpd { index: 0, .. }) => {}
        other => panic!("expected NotSpd, got {other:?}"),
    }
    let mut nan = Mixture::new(1, 1).unwrap();
    nan.push(&[f64::NAN], &[0.0], &[1.0]).unwrap();
    assert!(matches!(nan.validate(), Err(GiloError::NonFinite(_))));
    let mut k = single(1.0, &[0.0, 0.0], &[1.0, 0.0, 0.0, 1.0]);
    k.set_out_dim(Some(1)).unwrap();
    assert!(matches!(
        ops::apply(&k, &single(1.0, &[0.0, 0.0], &[1.0, 0.0, 0.0, 1.0]), &CullPolicy::NONE),
        Err(GiloError::Dimension(_))
    ));
    assert!(ops::apply(&k, &g, &CullPolicy { mass_eps: Some(-1.0), sigma_k: None }).is_err());
    assert!(ops::apply(&k, &g, &CullPolicy { mass_eps: None, sigma_k: Some(f64::NAN) }).is_err());
    assert!(Mixture::new(9, 1).is_err() && Mixture::new(0, 1).is_err() && Mixture::new(2, 0).is_err());
}
