//! Mixture-reduction tests: moment identities, recovery of split lobes, kNN Runnalls against a
//! brute-force greedy, the L2 error against the target count, the monotone Goldberger–Roweis
//! objective, determinism, signs, and degenerate inputs.

use gilo_core::synthetic::Rng;
use gilo_core::{Lobe, Mixture, ops};
use gilo_fit::merge::{
    self, GoldbergerOptions, GrInit, OwnedLobe, Reduction, RunnallsOptions, Target, merge_cost, merge_lobes,
};

/// A random SPD covariance `A Aᵀ + s² I` of scale about `sigma`.
fn random_cov(rng: &mut Rng, d: usize, sigma: f64) -> Vec<f64> {
    let a: Vec<f64> = (0..d * d).map(|_| rng.uniform(-sigma, sigma)).collect();
    let mut c = vec![0.0; d * d];
    for r in 0..d {
        for col in 0..d {
            c[r * d + col] = (0..d).map(|k| a[r * d + k] * a[col * d + k]).sum::<f64>();
        }
        c[r * d + r] += 0.25 * sigma * sigma;
    }
    c
}

fn random_mixture(seed: u64, n: usize, d: usize, channels: usize, negative_share: f64) -> Mixture {
    let mut rng = Rng::new(seed);
    let mut m = Mixture::new(d, channels).unwrap();
    for _ in 0..n {
        let sign = if rng.uniform(0.0, 1.0) < negative_share { -1.0 } else { 1.0 };
        let w: Vec<f64> = (0..channels).map(|_| sign * rng.uniform(0.1, 1.0)).collect();
        let mean: Vec<f64> = (0..d).map(|_| rng.uniform(0.0, 10.0)).collect();
        let sigma = rng.uniform(0.2, 0.6);
        m.push(&w, &mean, &random_cov(&mut rng, d, sigma)).unwrap();
    }
    m
}

fn l2_distance_sq(a: &Mixture, b: &Mixture) -> f64 {
    let aa = ops::inner_product(a, a).unwrap()[0];
    let ab = ops::inner_product(a, b).unwrap()[0];
    let bb = ops::inner_product(b, b).unwrap()[0];
    aa - 2.0 * ab + bb
}

/// Mass, first moment `∫ z f` and second moment `∫ z zᵀ f` of weighted Gaussians (channel 0).
fn moments(lobes: &[Lobe<'_>]) -> (f64, Vec<f64>, Vec<f64>) {
    let d = lobes[0].mean.len();
    let mut m0 = 0.0;
    let mut m1 = vec![0.0; d];
    let mut m2 = vec![0.0; d * d];
    for l in lobes {
        let w = l.weight[0];
        m0 += w;
        for r in 0..d {
            m1[r] += w * l.mean[r];
            for c in 0..d {
                m2[r * d + c] += w * (l.cov[r * d + c] + l.mean[r] * l.mean[c]);
            }
        }
    }
    (m0, m1, m2)
}

fn as_lobe(o: &OwnedLobe) -> Lobe<'_> {
    Lobe { weight: &o.weight, mean: &o.mean, cov: &o.cov }
}

fn assert_close(a: &[f64], b: &[f64], tol: f64, what: &str) {
    for (x, y) in a.iter().zip(b) {
        assert!((x - y).abs() <= tol * (1.0 + y.abs()), "{what}: {x} vs {y}");
    }
}

#[test]
fn merging_preserves_mass_mean_and_covariance() {
    for (d, k) in [(1, 2), (3, 2), (4, 5), (8, 3)] {
        let m = random_mixture(d as u64, k, d, 1, 0.0);
        let lobes: Vec<Lobe<'_>> = m.lobes().collect();
        let merged = merge_lobes(&lobes).unwrap();
        let (m0, m1, m2) = moments(&lobes);
        let (n0, n1, n2) = moments(&[as_lobe(&merged)]);
        assert!((m0 - n0).abs() < 1e-13 * m0);
        assert_close(&n1, &m1, 1e-12, "first moment");
        assert_close(&n2, &m2, 1e-12, "second moment");
    }
}

#[test]
fn merging_proportional_colours_preserves_every_channel() {
    let mut m = Mixture::new(2, 3).unwrap();
    m.push(&[0.2, 0.4, 0.6], &[0.0, 1.0], &[1.0, 0.2, 0.2, 0.5]).unwrap();
    m.push(&[0.1, 0.2, 0.3], &[2.0, -1.0], &[0.3, 0.0, 0.0, 0.7]).unwrap();
    let merged = merge_lobes(&m.lobes().collect::<Vec<_>>()).unwrap();
    assert_close(&merged.weight, &[0.3, 0.6, 0.9], 1e-15, "weights");
    let expected_mean = [(0.2 * 0.0 + 0.1 * 2.0) / 0.3, (0.2 * 1.0 - 0.1) / 0.3];
    assert_close(&merged.mean, &expected_mean, 1e-14, "mean");
}

#[test]
fn zero_mass_lobes_merge_for_free_without_nan() {
    let mut m = Mixture::new(2, 1).unwrap();
    m.push(&[0.0], &[0.0, 0.0], &[1.0, 0.0, 0.0, 1.0]).unwrap();
    m.push(&[0.0], &[2.0, 0.0], &[1.0, 0.0, 0.0, 1.0]).unwrap();
    let merged = merge_lobes(&m.lobes().collect::<Vec<_>>()).unwrap();
    assert_eq!(merged.mean, vec![1.0, 0.0]);
    assert_eq!(merged.cov, vec![2.0, 0.0, 0.0, 1.0]);
    assert_eq!(merge_cost(m.lobe(0), m.lobe(1)).unwrap(), 0.0);
}

#[test]
fn runnalls_cost_matches_its_formula() {
    let m = random_mixture(3, 2, 3, 1, 0.0);
    let merged = merge_lobes(&m.lobes().collect::<Vec<_>>()).unwrap();
    let logdet = |c: &[f64]| {
        let mut l = c.to_vec();
        assert!(gilo_core::linalg::cholesky_in_place(&mut l, 3));
        gilo_core::linalg::log_det_from_cholesky(&l, 3)
    };
    let (a, b) = (m.lobe(0), m.lobe(1));
    let expected = 0.5
        * ((a.weight[0] + b.weight[0]) * logdet(&merged.cov)
            - a.weight[0] * logdet(a.cov)
            - b.weight[0] * logdet(b.cov));
    assert!((merge_cost(a, b).unwrap() - expected).abs() < 1e-12);
    assert!(expected > 0.0);
    assert_eq!(merge::kl_divergence(a, a).unwrap(), 0.0);
    assert!(merge::kl_divergence(a, b).unwrap() > 0.0);
}

/// Six separated lobes, each split into four moment-preserving pieces (two ± offsets along two
/// axes, with the covariance reduced by `δ² e eᵀ`).
fn split_problem() -> (Mixture, Mixture) {
    let mut rng = Rng::new(77);
    let d = 3;
    let mut original = Mixture::new(d, 1).unwrap();
    for k in 0..6 {
        let mean = [10.0 * k as f64, rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0)];
        let mut cov = random_cov(&mut rng, d, 0.5);
        cov[0] += 1.0;
        cov[4] += 1.0;
        original.push(&[rng.uniform(0.5, 2.0)], &mean, &cov).unwrap();
    }
    let mut split = Mixture::new(d, 1).unwrap();
    let delta = 0.3;
    for lobe in original.lobes() {
        for (s0, s1) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
            let mean = [lobe.mean[0] + s0 * delta, lobe.mean[1] + s1 * delta, lobe.mean[2]];
            let mut cov = lobe.cov.to_vec();
            cov[0] -= delta * delta;
            cov[4] -= delta * delta;
            split.push(&[lobe.weight[0] / 4.0], &mean, &cov).unwrap();
        }
    }
    (original, split)
}

fn assert_recovers(original: &Mixture, reduced: &Mixture) {
    assert_eq!(reduced.len(), original.len());
    for o in original.lobes() {
        let r = reduced
            .lobes()
            .min_by(|a, b| (a.mean[0] - o.mean[0]).abs().total_cmp(&(b.mean[0] - o.mean[0]).abs()))
            .unwrap();
        assert_close(r.weight, o.weight, 1e-12, "weight");
        assert_close(r.mean, o.mean, 1e-12, "mean");
        assert_close(r.cov, o.cov, 1e-12, "cov");
    }
}

#[test]
fn reductions_recover_split_lobes() {
    let (original, split) = split_problem();
    let r = merge::reduce_runnalls(&split, Target::Count(6), &RunnallsOptions::default()).unwrap();
    assert_recovers(&original, &r.mixture);
    let kpp = GoldbergerOptions { init: GrInit::KMeansPlusPlus { seed: 5 }, ..GoldbergerOptions::default() };
    for opts in [GoldbergerOptions::default(), kpp, GoldbergerOptions { candidates: None, ..kpp }] {
        let g = merge::reduce_goldberger(&split, 6, &opts).unwrap();
        assert_recovers(&original, &g.mixture);
    }
}

#[test]
fn cost_threshold_stops_at_the_natural_size() {
    let (original, split) = split_problem();
    let total_mass: f64 = split.total_mass()[0];
    let r = merge::reduce_runnalls(&split, Target::MaxCost(0.2 * total_mass), &RunnallsOptions::default()).unwrap();
    assert_recovers(&original, &r.mixture);
    assert!(r.merge_costs.iter().all(|c| *c <= 0.2 * total_mass));
    // The next merge (two separated lobes) would cost more than the threshold.
    let next = merge::reduce_runnalls(&split, Target::Count(5), &RunnallsOptions::default()).unwrap();
    assert!(*next.merge_costs.last().unwrap() > 0.2 * total_mass);
    let none = merge::reduce_runnalls(&split, Target::MaxCost(0.0), &RunnallsOptions::default()).unwrap();
    assert_eq!(none.mixture.len(), split.len());
}

/// The O(N³) textbook greedy: scan all same-sign pairs for the least cost each round.
fn brute_force_runnalls(m: &Mixture, target: usize) -> (Vec<OwnedLobe>, Vec<f64>) {
    let mut lobes: Vec<OwnedLobe> = m
        .lobes()
        .map(|l| OwnedLobe { weight: l.weight.to_vec(), mean: l.mean.to_vec(), cov: l.cov.to_vec() })
        .collect();
    let positive = |l: &OwnedLobe| l.weight.iter().sum::<f64>() >= 0.0;
    let mut costs = Vec::new();
    while lobes.len() > target {
        let mut best = (f64::INFINITY, 0, 0);
        for i in 0..lobes.len() {
            for j in i + 1..lobes.len() {
                if positive(&lobes[i]) == positive(&lobes[j]) {
                    let c = merge_cost(as_lobe(&lobes[i]), as_lobe(&lobes[j])).unwrap();
                    if c < best.0 {
                        best = (c, i, j);
                    }
                }
            }
        }
        let (c, i, j) = best;
        let merged = merge_lobes(&[as_lobe(&lobes[i]), as_lobe(&lobes[j])]).unwrap();
        lobes.remove(j);
        lobes[i] = merged;
        costs.push(c);
    }
    (lobes, costs)
}

#[test]
fn knn_runnalls_matches_brute_force() {
    let m = random_mixture(21, 60, 2, 1, 0.3);
    let (brute, brute_costs) = brute_force_runnalls(&m, 15);
    // With every lobe a candidate, the heap greedy makes exactly the brute-force merges.
    let exact = merge::reduce_runnalls(&m, Target::Count(15), &RunnallsOptions { neighbours: 60 }).unwrap();
    assert_close(&exact.merge_costs, &brute_costs, 1e-10, "merge costs");
    let mut brute_mix = Mixture::new(2, 1).unwrap();
    for l in &brute {
        brute_mix.push(&l.weight, &l.mean, &l.cov).unwrap();
    }
    assert!(l2_distance_sq(&exact.mixture, &brute_mix).abs() < 1e-12);
    // With 8 neighbours the merges are nearly the same: equal total cost within 2 %.
    let knn = merge::reduce_runnalls(&m, Target::Count(15), &RunnallsOptions { neighbours: 8 }).unwrap();
    let (a, b): (f64, f64) = (knn.merge_costs.iter().sum(), brute_costs.iter().sum());
    assert!((a - b).abs() <= 0.02 * b, "kNN total cost {a} vs brute force {b}");
}

#[test]
fn l2_error_falls_as_the_target_count_grows() {
    let m = random_mixture(8, 200, 2, 1, 0.0);
    let mut last = f64::INFINITY;
    for target in [5, 10, 25, 50, 100, 150] {
        let r = merge::reduce_runnalls(&m, Target::Count(target), &RunnallsOptions::default()).unwrap();
        let g = merge::reduce_goldberger(&m, target, &GoldbergerOptions::default()).unwrap();
        let (er, eg) = (l2_distance_sq(&m, &r.mixture), l2_distance_sq(&m, &g.mixture));
        assert!(er < last, "Runnalls at {target}: {er} after {last}");
        assert!(eg.is_finite() && eg >= -1e-12);
        last = er;
    }
}

fn assert_nonincreasing(h: &[f64]) {
    for w in h.windows(2) {
        assert!(w[1] <= w[0] * (1.0 + 1e-12) + 1e-15, "objective rose: {h:?}");
    }
}

#[test]
fn goldberger_objective_never_rises() {
    let m = random_mixture(13, 300, 3, 2, 0.2);
    for init in [GrInit::KMeansPlusPlus { seed: 1 }, GrInit::Runnalls(RunnallsOptions::default())] {
        for candidates in [Some(4), None] {
            let opts = GoldbergerOptions { init, candidates, max_iters: 30, ..GoldbergerOptions::default() };
            let g = merge::reduce_goldberger(&m, 40, &opts).unwrap();
            assert!(g.objective_history.len() >= 2, "{:?}", g.objective_history);
            assert_nonincreasing(&g.objective_history);
            assert!(g.mixture.len() <= 40);
            check_signs_and_mass(&m, &g);
        }
    }
}

#[test]
fn reductions_are_deterministic_given_the_seed() {
    let m = random_mixture(17, 150, 4, 1, 0.1);
    let opts = |seed| GoldbergerOptions { init: GrInit::KMeansPlusPlus { seed }, ..GoldbergerOptions::default() };
    let a = merge::reduce_goldberger(&m, 20, &opts(3)).unwrap();
    let b = merge::reduce_goldberger(&m, 20, &opts(3)).unwrap();
    assert_eq!(a.mixture, b.mixture);
    assert_eq!(a.assignment, b.assignment);
    let c = merge::reduce_goldberger(&m, 20, &opts(4)).unwrap();
    assert_ne!(a.assignment, c.assignment);
    let r1 = merge::reduce_runnalls(&m, Target::Count(20), &RunnallsOptions::default()).unwrap();
    let r2 = merge::reduce_runnalls(&m, Target::Count(20), &RunnallsOptions::default()).unwrap();
    assert_eq!(r1.mixture, r2.mixture);
}

/// Every output lobe gathers inputs of one sign, and its weights are their sum per channel.
fn check_signs_and_mass(input: &Mixture, r: &Reduction) {
    let c = input.channels();
    let mut sums = vec![0.0; r.mixture.len() * c];
    let mut sign = vec![None; r.mixture.len()];
    for (i, &k) in r.assignment.iter().enumerate() {
        let w = input.lobe(i).weight;
        let positive = w.iter().sum::<f64>() >= 0.0;
        assert!(sign[k].is_none_or(|s| s == positive), "lobe {k} mixes signs");
        sign[k] = Some(positive);
        for (s, v) in sums[k * c..(k + 1) * c].iter_mut().zip(w) {
            *s += v;
        }
    }
    assert_close(r.mixture.weights(), &sums, 1e-12, "weights");
    r.mixture.validate().unwrap();
}

#[test]
fn signs_are_never_mixed_and_channels_are_preserved() {
    let m = random_mixture(29, 400, 3, 3, 0.4);
    let r = merge::reduce_runnalls(&m, Target::Count(50), &RunnallsOptions::default()).unwrap();
    assert_eq!(r.mixture.len(), 50);
    check_signs_and_mass(&m, &r);
    assert_close(&r.mixture.total_mass(), &m.total_mass(), 1e-12, "total mass");
    // Down to one lobe per sign, and no further.
    let r = merge::reduce_runnalls(&m, Target::Count(1), &RunnallsOptions::default()).unwrap();
    assert_eq!(r.mixture.len(), 2);
    check_signs_and_mass(&m, &r);
}

#[test]
fn degenerate_inputs() {
    let opts = RunnallsOptions::default();
    let empty = Mixture::new(3, 1).unwrap();
    assert!(merge::reduce_runnalls(&empty, Target::Count(4), &opts).unwrap().mixture.is_empty());
    assert!(merge::reduce_goldberger(&empty, 4, &GoldbergerOptions::default()).unwrap().mixture.is_empty());
    let m = random_mixture(1, 10, 1, 1, 0.0);
    let same = merge::reduce_runnalls(&m, Target::Count(50), &opts).unwrap();
    assert_eq!(same.mixture, m);
    assert_eq!(same.assignment, (0..10).collect::<Vec<_>>());
    let g = merge::reduce_goldberger(&m, 50, &GoldbergerOptions::default()).unwrap();
    assert_eq!(g.mixture.len(), 10);
    assert!(merge::reduce_runnalls(&m, Target::Count(0), &opts).is_err());
    assert!(merge::reduce_runnalls(&m, Target::MaxCost(f64::NAN), &opts).is_err());
    assert!(merge::reduce_runnalls(&m, Target::Count(2), &RunnallsOptions { neighbours: 0 }).is_err());
    assert!(merge::reduce_goldberger(&m, 0, &GoldbergerOptions::default()).is_err());
    assert!(merge_lobes(&[]).is_err());
    let mut bad = Mixture::new(2, 1).unwrap();
    bad.push(&[1.0], &[0.0, 0.0], &[1.0, 2.0, 2.0, 1.0]).unwrap();
    assert!(merge::reduce_runnalls(&bad, Target::Count(1), &opts).is_err());
    // Identical lobes (zero distance everywhere) reduce without NaN.
    let mut dup = Mixture::new(2, 1).unwrap();
    for _ in 0..40 {
        dup.push(&[0.5], &[1.0, 1.0], &[0.1, 0.0, 0.0, 0.1]).unwrap();
    }
    let r = merge::reduce_runnalls(&dup, Target::Count(3), &opts).unwrap();
    assert_eq!(r.mixture.len(), 3);
    r.mixture.validate().unwrap();
    let g = merge::reduce_goldberger(&dup, 3, &GoldbergerOptions::default()).unwrap();
    g.mixture.validate().unwrap();
}

#[test]
fn kernels_keep_their_split_and_metadata() {
    let mut k = gilo_core::synthetic::spread_kernel(&mut Rng::new(4), 100, 2, 2, 10.0, 0.3).unwrap();
    k.meta.insert("origin".into(), "test".into());
    let r = merge::reduce_runnalls(&k, Target::Count(30), &RunnallsOptions::default()).unwrap();
    assert_eq!(r.mixture.out_dim(), Some(2));
    assert_eq!(r.mixture.meta.get("origin"), k.meta.get("origin"));
    check_signs_and_mass(&k, &r);
}
