//! Culling: the kept set is exactly the pairs above the threshold, the recorded bound holds
//! against the true L1 error (by quadrature), and the index avoids touching far pairs.

mod common;
use common::*;
use gilo_core::{CullPolicy, Mixture, ops};

/// A 3D kernel (x: 2, y: 1) whose lobes spread along y, and a 1D input of narrow lobes.
fn spread_problem(rng: &mut Rng, n_kernel: usize, n_input: usize) -> (Mixture, Mixture) {
    let mut k = Mixture::new_kernel(3, 2, 1).unwrap();
    for _ in 0..n_kernel {
        let mean = [rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), rng.uniform(0.0, 10.0)];
        let s = rng.uniform(0.01, 0.04);
        let c = rng.uniform(-0.3, 0.3) * s;
        k.push(&[rng.uniform(-0.3, 1.0)], &mean, &[s, 0.0, c, 0.0, s, 0.0, c, 0.0, s]).unwrap();
    }
    let mut g = Mixture::new(1, 1).unwrap();
    for _ in 0..n_input {
        g.push(&[rng.uniform(0.2, 1.0)], &[rng.uniform(0.0, 10.0)], &[rng.uniform(0.001, 0.01)]).unwrap();
    }
    (k, g)
}

#[test]
fn mass_culling_keeps_exactly_the_pairs_above_eps() {
    let mut rng = Rng::new(21);
    let (k, g) = spread_problem(&mut rng, 400, 30);
    let (full, _) = ops::apply(&k, &g, &CullPolicy::NONE).unwrap();
    for eps in [1e-12, 1e-6, 1e-3] {
        let policy = CullPolicy { mass_eps: Some(eps), sigma_k: None };
        let (culled, stats) = ops::apply(&k, &g, &policy).unwrap();
        let expected: Vec<usize> = (0..full.len()).filter(|&i| full.lobe(i).weight[0].abs() > eps).collect();
        assert_eq!(culled.len(), expected.len(), "eps {eps}");
        for (c, &i) in expected.iter().enumerate() {
            assert_eq!(culled.lobe(c).weight, full.lobe(i).weight);
            assert_eq!(culled.lobe(c).mean, full.lobe(i).mean);
        }
        assert!(stats.pairs_evaluated < stats.pairs_total / 2, "index must skip far pairs: {stats:?}");
        let exact_dropped: f64 = (0..full.len()).map(|i| full.lobe(i).weight[0].abs()).filter(|w| *w <= eps).sum();
        assert!(
            (stats.dropped_mass_exact[0] <= exact_dropped * (1.0 + 1e-12))
                && stats.dropped_mass_bound[0] >= exact_dropped * (1.0 - 1e-12)
        );
        assert_eq!(culled.meta["cull"]["pairs_kept"], expected.len());
    }
}

#[test]
fn recorded_bound_holds_against_true_l1_error() {
    let mut rng = Rng::new(22);
    let (k, g) = spread_problem(&mut rng, 60, 6);
    let policy = CullPolicy { mass_eps: Some(2e-3), sigma_k: None };
    let (full, _) = ops::apply(&k, &g, &CullPolicy::NONE).unwrap();
    let (culled, stats) = ops::apply(&k, &g, &policy).unwrap();
    assert!(culled.len() < full.len());
    let (fe, ce) = (full.evaluator().unwrap(), culled.evaluator().unwrap());
    let (mut a, mut b) = ([0.0], [0.0]);
    let mut f = |x: &[f64]| {
        fe.eval_into(x, &mut a).unwrap();
        ce.eval_into(x, &mut b).unwrap();
        (a[0] - b[0]).abs()
    };
    let l1 = integrate_box(&mut f, &[-2.5, -2.5], &[2.5, 2.5], 60, 6);
    assert!(l1 > 0.0 && l1 <= stats.dropped_mass_bound[0], "L1 {l1:e} vs bound {:e}", stats.dropped_mass_bound[0]);
}

#[test]
fn sigma_culling_matches_brute_force_box_test() {
    let mut rng = Rng::new(23);
    let (k, g) = spread_problem(&mut rng, 300, 20);
    let kk = 3.0;
    let (culled, stats) = ops::apply(&k, &g, &CullPolicy { mass_eps: None, sigma_k: Some(kk) }).unwrap();
    let mut expected = 0;
    for gl in g.lobes() {
        for kl in k.lobes() {
            let (my, sy) = (kl.mean[2], kl.cov[8].sqrt());
            if (my - gl.mean[0]).abs() <= kk * (sy + gl.cov[0].sqrt()) {
                expected += 1;
            }
        }
    }
    assert_eq!(culled.len(), expected);
    assert_eq!(stats.pairs_kept as usize, expected);
    assert!(stats.pairs_evaluated < stats.pairs_total);
}

#[test]
fn compose_culling_keeps_pairs_above_eps() {
    let mut rng = Rng::new(24);
    let (k1, _) = spread_problem(&mut rng, 200, 0);
    let mut k2 = Mixture::new_kernel(2, 1, 1).unwrap();
    for _ in 0..50 {
        k2.push(&[1.0], &[rng.uniform(0.0, 10.0), rng.uniform(-1.0, 1.0)], &[0.01, 0.002, 0.002, 0.05]).unwrap();
    }
    let (full, _) = ops::compose(&k1, &k2, &CullPolicy::NONE).unwrap();
    let (culled, stats) = ops::compose(&k1, &k2, &CullPolicy { mass_eps: Some(1e-4), sigma_k: None }).unwrap();
    let expected = full.weights().iter().filter(|w| w.abs() > 1e-4).count();
    assert_eq!(culled.len(), expected);
    assert!(stats.pairs_evaluated < stats.pairs_total);
}

#[test]
fn streaming_respects_the_chunk_size_and_order() {
    let mut rng = Rng::new(25);
    let (k, g) = spread_problem(&mut rng, 500, 40);
    let (whole, _) = ops::apply(&k, &g, &CullPolicy::NONE).unwrap();
    let mut joined = Mixture::new(2, 1).unwrap();
    let mut max_chunk = 0;
    let opts = ops::StreamOptions { chunk_lobes: 1000 };
    ops::apply_stream(&k, &g, &CullPolicy::NONE, opts, &mut |c| {
        max_chunk = max_chunk.max(c.len());
        joined.extend_from(&c)
    })
    .unwrap();
    assert!(max_chunk <= 1000 + 4096, "chunks stay bounded: {max_chunk}");
    assert_eq!(joined.weights(), whole.weights());
    assert_eq!(joined.covs(), whole.covs());
}

#[test]
fn results_are_bitwise_deterministic() {
    let mut rng = Rng::new(26);
    let (k, g) = spread_problem(&mut rng, 300, 30);
    let p = CullPolicy { mass_eps: Some(1e-9), sigma_k: None };
    let a = ops::apply(&k, &g, &p).unwrap().0;
    for _ in 0..3 {
        assert_eq!(ops::apply(&k, &g, &p).unwrap().0, a);
    }
}

#[test]
fn engine_matches_the_plain_reference_loop() {
    let (k, g) = gilo_core::synthetic::apply_bench_case(2, 2, 50, 20, 3).unwrap();
    let fast = ops::apply(&k, &g, &CullPolicy::NONE).unwrap().0;
    let slow = gilo_core::reference::apply_naive(&k, &g).unwrap();
    assert_eq!(fast.len(), slow.len());
    for i in 0..fast.len() {
        let (a, b) = (fast.lobe(i), slow.lobe(i));
        assert!((a.weight[0] - b.weight[0]).abs() <= 1e-12 * b.weight[0].abs().max(1e-300));
        for (x, y) in a.mean.iter().chain(a.cov).zip(b.mean.iter().chain(b.cov)) {
            assert!((x - y).abs() <= 1e-12 * (1.0 + y.abs()));
        }
    }
}
