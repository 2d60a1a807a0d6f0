//! Every closed form of MATH.md §1–§6 and ∫A·B against numerical quadrature or direct
//! evaluation, for dims 1–4 and several (n_x, n_y) splits. Target: ≤ 1e-8 relative.

mod common;
use common::*;
use gilo_core::{CullPolicy, Mixture, ops};

const TOL: f64 = 1e-8;

/// Quadrature settings per number of integrated axes (panels, order): enough for ≤ 1e-10.
fn grid(d: usize) -> (usize, usize) {
    match d {
        1 => (48, 12),
        2 => (30, 10),
        _ => (16, 8),
    }
}

fn splits() -> Vec<(usize, usize)> {
    vec![(1, 1), (2, 1), (1, 2), (3, 1), (2, 2), (1, 3)]
}

#[test]
fn apply_matches_quadrature() {
    for (s, (nx, ny)) in splits().into_iter().enumerate() {
        let mut rng = Rng::new(100 + s as u64);
        let n_k = if ny == 3 { 2 } else { 4 };
        let kernel = random_kernel(&mut rng, n_k, nx, ny, 1).unwrap();
        let input = random_mixture(&mut rng, 2, ny, 1, 0.3, 0.6).unwrap();
        let (u, stats) = ops::apply(&kernel, &input, &CullPolicy::NONE).unwrap();
        assert_eq!(u.len(), n_k * 2);
        assert_eq!(stats.pairs_kept, (n_k * 2) as u64);
        let y_coords: Vec<usize> = (nx..nx + ny).collect();
        let all: Vec<usize> = (0..ny).collect();
        let (lo, hi) = support_box(&[(&kernel, &y_coords), (&input, &all)], 9.0);
        let (panels, order) = grid(ny);
        let mut pairs = Vec::new();
        for x in probe_points(&mut rng, 3, nx) {
            let mut f = |y: &[f64]| {
                let xy: Vec<f64> = x.iter().chain(y).copied().collect();
                value(&kernel, &xy, 0) * value(&input, y, 0)
            };
            let reference = integrate_box(&mut f, &lo, &hi, panels, order);
            pairs.push((value(&u, &x, 0), reference));
        }
        let err = max_rel_error(&pairs);
        assert!(err <= TOL, "apply ({nx},{ny}): rel error {err:e}");
    }
}

#[test]
fn compose_matches_quadrature() {
    for (s, (nx, ny, nz)) in [(1, 1, 1), (2, 1, 1), (1, 2, 1), (1, 1, 2), (2, 2, 2)].into_iter().enumerate() {
        let mut rng = Rng::new(200 + s as u64);
        let k1 = random_kernel(&mut rng, 3, nx, ny, 1).unwrap();
        let k2 = random_kernel(&mut rng, 3, ny, nz, 1).unwrap();
        let (k12, _) = ops::compose(&k1, &k2, &CullPolicy::NONE).unwrap();
        assert_eq!((k12.dim(), k12.out_dim()), (nx + nz, Some(nx)));
        let y1: Vec<usize> = (nx..nx + ny).collect();
        let y2: Vec<usize> = (0..ny).collect();
        let (lo, hi) = support_box(&[(&k1, &y1), (&k2, &y2)], 9.0);
        let (panels, order) = grid(ny);
        let mut pairs = Vec::new();
        for xz in probe_points(&mut rng, 3, nx + nz) {
            let (x, z) = xz.split_at(nx);
            let mut f = |y: &[f64]| {
                let xy: Vec<f64> = x.iter().chain(y).copied().collect();
                let yz: Vec<f64> = y.iter().chain(z).copied().collect();
                value(&k1, &xy, 0) * value(&k2, &yz, 0)
            };
            pairs.push((value(&k12, &xz, 0), integrate_box(&mut f, &lo, &hi, panels, order)));
        }
        let err = max_rel_error(&pairs);
        assert!(err <= TOL, "compose ({nx},{ny},{nz}): rel error {err:e}");
    }
}

#[test]
fn marginal_matches_quadrature() {
    for (s, (nx, ny)) in splits().into_iter().enumerate() {
        let mut rng = Rng::new(300 + s as u64);
        let kernel = random_kernel(&mut rng, 3, nx, ny, 2).unwrap();
        let keep: Vec<usize> = (0..nx).collect();
        let m = ops::marginal(&kernel, &keep).unwrap();
        let y: Vec<usize> = (nx..nx + ny).collect();
        let (lo, hi) = support_box(&[(&kernel, &y)], 10.0);
        let (panels, order) = grid(ny);
        let mut pairs = Vec::new();
        for x in probe_points(&mut rng, 3, nx) {
            for c in 0..2 {
                let mut f = |yv: &[f64]| {
                    let xy: Vec<f64> = x.iter().chain(yv).copied().collect();
                    value(&kernel, &xy, c)
                };
                pairs.push((value(&m, &x, c), integrate_box(&mut f, &lo, &hi, panels, order)));
            }
        }
        let err = max_rel_error(&pairs);
        assert!(err <= TOL, "marginal ({nx},{ny}): rel error {err:e}");
    }
}

#[test]
fn inner_product_matches_quadrature() {
    for d in 1..=4 {
        let mut rng = Rng::new(400 + d as u64);
        let (lo_s, hi_s) = if d == 4 { (0.4, 0.6) } else { (0.25, 0.6) };
        let a = random_mixture(&mut rng, 2, d, 3, lo_s, hi_s).unwrap();
        let b = random_mixture(&mut rng, 2, d, 1, lo_s, hi_s).unwrap();
        let got = ops::inner_product(&a, &b).unwrap();
        let all: Vec<usize> = (0..d).collect();
        let sigmas = if d == 4 { 7.5 } else { 9.0 };
        let (lo, hi) = support_box(&[(&a, &all), (&b, &all)], sigmas);
        let (panels, order) = if d == 4 { (11, 7) } else { grid(d) };
        let (ea, eb) = (a.evaluator().unwrap(), b.evaluator().unwrap());
        let mut pairs = Vec::new();
        for (c, g) in got.iter().enumerate() {
            let (mut va, mut vb) = (vec![0.0; 3], vec![0.0; 1]);
            let mut f = |z: &[f64]| {
                ea.eval_into(z, &mut va).unwrap();
                eb.eval_into(z, &mut vb).unwrap();
                va[c] * vb[0]
            };
            pairs.push((*g, integrate_box(&mut f, &lo, &hi, panels, order)));
        }
        let err = max_rel_error(&pairs);
        let tol = TOL;
        assert!(err <= tol, "inner product d={d}: rel error {err:e}");
    }
}

#[test]
fn condition_matches_direct_evaluation() {
    for (s, (nx, ny)) in splits().into_iter().enumerate() {
        let mut rng = Rng::new(500 + s as u64);
        let kernel = random_kernel(&mut rng, 5, nx, ny, 1).unwrap();
        let y0: Vec<f64> = (0..ny).map(|_| rng.uniform(-1.0, 1.0)).collect();
        let slice = ops::condition(&kernel, &y0).unwrap();
        let pairs: Vec<(f64, f64)> = probe_points(&mut rng, 6, nx)
            .into_iter()
            .map(|x| {
                let xy: Vec<f64> = x.iter().chain(&y0).copied().collect();
                (value(&slice, &x, 0), value(&kernel, &xy, 0))
            })
            .collect();
        assert!(max_rel_error(&pairs) <= TOL, "condition ({nx},{ny})");
    }
}

#[test]
fn condition_on_output_coordinates_matches_direct_evaluation() {
    // Slicing a 4D (x, y | s, t) kernel at a surface point (x, y), the PRT direction of fitting.
    let mut rng = Rng::new(550);
    let kernel = random_kernel(&mut rng, 5, 2, 2, 3).unwrap();
    let at = [0.3, -0.2];
    let slice = ops::condition_on(&kernel, &[0, 1], &at).unwrap();
    assert_eq!((slice.dim(), slice.out_dim()), (2, None));
    for st in probe_points(&mut rng, 5, 2) {
        let p = [at[0], at[1], st[0], st[1]];
        let (a, b) = (slice.eval(&st).unwrap(), kernel.eval(&p).unwrap());
        let pairs: Vec<(f64, f64)> = a.into_iter().zip(b).collect();
        assert!(max_rel_error(&pairs) <= TOL);
    }
}

#[test]
fn product_and_partial_product_match_pointwise() {
    for d in 1..=4 {
        let mut rng = Rng::new(600 + d as u64);
        let a = random_mixture(&mut rng, 3, d, 2, 0.2, 0.8).unwrap();
        let b = random_mixture(&mut rng, 2, d, 1, 0.2, 0.8).unwrap();
        let p = ops::product(&a, &b).unwrap();
        let mut pairs = Vec::new();
        for z in probe_points(&mut rng, 5, d) {
            for c in 0..2 {
                pairs.push((value(&p, &z, c), value(&a, &z, c) * value(&b, &z, 0)));
            }
        }
        assert!(max_rel_error(&pairs) <= TOL, "product d={d}");
    }
    for (d, coords) in [(2, vec![0]), (2, vec![1]), (3, vec![2, 0]), (4, vec![1, 3])] {
        let mut rng = Rng::new(700 + d as u64);
        let a = random_mixture(&mut rng, 3, d, 1, 0.2, 0.8).unwrap();
        let b = random_mixture(&mut rng, 2, coords.len(), 1, 0.2, 0.8).unwrap();
        let p = ops::partial_product(&a, &coords, &b).unwrap();
        let mut pairs = Vec::new();
        for z in probe_points(&mut rng, 5, d) {
            let hz: Vec<f64> = coords.iter().map(|&k| z[k]).collect();
            pairs.push((value(&p, &z, 0), value(&a, &z, 0) * value(&b, &hz, 0)));
        }
        assert!(max_rel_error(&pairs) <= TOL, "partial product d={d} on {coords:?}");
    }
}

#[test]
fn multichannel_weights_broadcast() {
    let mut rng = Rng::new(800);
    let kernel = random_kernel(&mut rng, 3, 2, 1, 3).unwrap();
    let input = random_mixture(&mut rng, 2, 1, 1, 0.3, 0.6).unwrap();
    let (u, _) = ops::apply(&kernel, &input, &CullPolicy::NONE).unwrap();
    assert_eq!(u.channels(), 3);
    let three = random_mixture(&mut rng, 2, 1, 2, 0.3, 0.6).unwrap();
    assert!(ops::apply(&kernel, &three, &CullPolicy::NONE).is_err());
    let _ = Mixture::new(1, 1).unwrap();
}
