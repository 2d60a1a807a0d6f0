//! Algebraic identities of the operator algebra: composition consistency, associativity,
//! linearity, and conditioning as the limit of applying a narrowing input.

mod common;
use common::*;
use gilo_core::{CullPolicy, Mixture, ops};

fn close_at_points(a: &Mixture, b: &Mixture, points: &[Vec<f64>], tol: f64, what: &str) {
    let pairs: Vec<(f64, f64)> =
        points.iter().flat_map(|p| a.eval(p).unwrap().into_iter().zip(b.eval(p).unwrap())).collect();
    let err = max_rel_error(&pairs);
    assert!(err <= tol, "{what}: rel error {err:e}");
}

#[test]
fn apply_of_composition_equals_sequential_apply() {
    let mut rng = Rng::new(1);
    let k1 = random_kernel(&mut rng, 4, 2, 1, 1).unwrap();
    let k2 = random_kernel(&mut rng, 5, 1, 2, 3).unwrap();
    let g = random_mixture(&mut rng, 3, 2, 1, 0.2, 0.6).unwrap();
    let none = CullPolicy::NONE;
    let (k12, _) = ops::compose(&k1, &k2, &none).unwrap();
    let (direct, _) = ops::apply(&k12, &g, &none).unwrap();
    let (inner, _) = ops::apply(&k2, &g, &none).unwrap();
    let (sequential, _) = ops::apply(&k1, &inner, &none).unwrap();
    assert_eq!(direct.len(), sequential.len());
    close_at_points(&direct, &sequential, &probe_points(&mut rng, 10, 2), 1e-11, "K12[g] vs K1[K2[g]]");
}

#[test]
fn composition_is_associative() {
    let mut rng = Rng::new(2);
    let k1 = random_kernel(&mut rng, 3, 1, 2, 1).unwrap();
    let k2 = random_kernel(&mut rng, 3, 2, 1, 1).unwrap();
    let k3 = random_kernel(&mut rng, 3, 1, 1, 1).unwrap();
    let none = CullPolicy::NONE;
    let left = ops::compose(&ops::compose(&k1, &k2, &none).unwrap().0, &k3, &none).unwrap().0;
    let right = ops::compose(&k1, &ops::compose(&k2, &k3, &none).unwrap().0, &none).unwrap().0;
    assert_eq!((left.dim(), left.out_dim()), (2, Some(1)));
    close_at_points(&left, &right, &probe_points(&mut rng, 10, 2), 1e-11, "(K1K2)K3 vs K1(K2K3)");
}

#[test]
fn apply_is_linear_in_the_input() {
    let mut rng = Rng::new(3);
    let k = random_kernel(&mut rng, 6, 2, 2, 1).unwrap();
    let g1 = random_mixture(&mut rng, 2, 2, 1, 0.2, 0.6).unwrap();
    let g2 = random_mixture(&mut rng, 3, 2, 1, 0.2, 0.6).unwrap();
    let (a, b) = (1.7, -0.6);
    let scaled = |g: &Mixture, s: f64| {
        let mut g = g.clone();
        g.weights_mut().iter_mut().for_each(|w| *w *= s);
        g
    };
    let mut sum = scaled(&g1, a);
    sum.extend_from(&scaled(&g2, b)).unwrap();
    let none = CullPolicy::NONE;
    let lhs = ops::apply(&k, &sum, &none).unwrap().0;
    let mut rhs = ops::apply(&k, &scaled(&g1, a), &none).unwrap().0;
    rhs.extend_from(&ops::apply(&k, &scaled(&g2, b), &none).unwrap().0).unwrap();
    close_at_points(&lhs, &rhs, &probe_points(&mut rng, 10, 2), 1e-12, "linearity");
}

#[test]
fn conditioning_is_the_limit_of_a_narrowing_input() {
    let mut rng = Rng::new(4);
    let k = random_kernel(&mut rng, 5, 2, 1, 1).unwrap();
    let y0 = 0.37;
    let slice = ops::condition(&k, &[y0]).unwrap();
    let points = probe_points(&mut rng, 10, 2);
    let mut last = f64::INFINITY;
    for s in [1e-1, 1e-2, 1e-3, 1e-4] {
        let mut g = Mixture::new(1, 1).unwrap();
        g.push(&[1.0], &[y0], &[s * s]).unwrap();
        let u = ops::apply(&k, &g, &CullPolicy::NONE).unwrap().0;
        let pairs: Vec<(f64, f64)> = points.iter().map(|p| (value(&u, p, 0), value(&slice, p, 0))).collect();
        let err = max_rel_error(&pairs);
        assert!(err < last, "error must shrink as the input narrows: {err:e} after {last:e}");
        last = err;
    }
    assert!(last < 1e-6, "width 1e-4 should be within 1e-6, got {last:e}");
}
