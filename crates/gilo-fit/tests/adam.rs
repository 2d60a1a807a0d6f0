//! Adam tests: convergence on a quadratic, bit-exact resume through serde, schedules, and lobe
//! edits that keep the moments of surviving parameters.

use gilo_core::synthetic::Rng;
use gilo_fit::adam::{Adam, AdamConfig, ParamGroup, Schedule};

/// Gradient of `½ Σ a_i (θ_i − c_i)²`.
fn quad_grad(params: &[f64], a: &[f64], c: &[f64]) -> Vec<f64> {
    params.iter().zip(a).zip(c).map(|((p, a), c)| a * (p - c)).collect()
}

fn problem(n_lobes: usize) -> (Adam, Vec<f64>, Vec<f64>, Vec<f64>) {
    let groups = vec![
        ParamGroup::per_lobe("weight", 0.05, 1, n_lobes),
        ParamGroup::per_lobe("mean", 0.02, 3, n_lobes)
            .with_schedule(Schedule::ExponentialTo { final_factor: 0.01, steps: 500 }),
        ParamGroup::per_lobe("cholesky", 0.01, 6, n_lobes).with_schedule(Schedule::Cosine { steps: 400, floor: 0.05 }),
        ParamGroup { name: "global".into(), lr: 0.03, len: 2, lobe_stride: 0, schedule: Schedule::Constant },
    ];
    let adam = Adam::new(AdamConfig::default(), groups).unwrap();
    let n = adam.len();
    let mut rng = Rng::new(42);
    let params = (0..n).map(|_| rng.uniform(-1.0, 1.0)).collect();
    let a = (0..n).map(|_| rng.uniform(0.1, 10.0)).collect();
    let c = (0..n).map(|_| rng.uniform(-1.0, 1.0)).collect();
    (adam, params, a, c)
}

fn run(adam: &mut Adam, params: &mut [f64], a: &[f64], c: &[f64], steps: usize) {
    for _ in 0..steps {
        let g = quad_grad(params, a, c);
        adam.step(params, &g).unwrap();
    }
}

#[test]
fn converges_on_a_quadratic() {
    // Ill-conditioned quadratic (curvatures 0.1..10), every group annealed to zero.
    let (template, mut params, a, c) = problem(5);
    let anneal = Schedule::Cosine { steps: 2000, floor: 0.0 };
    let groups = template.groups().iter().map(|g| g.clone().with_schedule(anneal)).collect();
    let mut adam = Adam::new(AdamConfig::default(), groups).unwrap();
    let dist = |p: &[f64]| p.iter().zip(&c).map(|(p, c)| (p - c).abs()).fold(0.0f64, f64::max);
    let start = dist(&params);
    run(&mut adam, &mut params, &a, &c, 2000);
    assert!(dist(&params) < 1e-3 * start, "{} from {start}", dist(&params));
    assert_eq!(adam.steps(), 2000);
}

#[test]
fn checkpoint_resumes_bit_exactly() {
    let (mut straight, mut p_straight, a, c) = problem(4);
    let (mut first, mut p_resumed, _, _) = problem(4);
    run(&mut straight, &mut p_straight, &a, &c, 20);
    run(&mut first, &mut p_resumed, &a, &c, 10);
    let json = serde_json::to_string(&first).unwrap();
    let mut resumed: Adam = serde_json::from_str(&json).unwrap();
    assert_eq!(resumed, first);
    run(&mut resumed, &mut p_resumed, &a, &c, 10);
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&p_straight), bits(&p_resumed));
    assert_eq!(bits(straight.moments().0), bits(resumed.moments().0));
    assert_eq!(bits(straight.moments().1), bits(resumed.moments().1));
    assert_eq!(straight.steps(), resumed.steps());
}

#[test]
fn first_step_moves_each_parameter_by_its_learning_rate() {
    // With bias correction, step 1 moves every parameter by lr·g/(|g| + ε') ≈ lr·sign(g).
    let (mut adam, mut params, a, c) = problem(2);
    let before = params.clone();
    let g = quad_grad(&params, &a, &c);
    adam.step(&mut params, &g).unwrap();
    for name in ["weight", "mean", "cholesky", "global"] {
        let range = adam.group_range(name).unwrap();
        let lr = adam.groups().iter().find(|gr| gr.name == name).unwrap().lr;
        for i in range {
            let moved = before[i] - params[i];
            assert!((moved - lr * g[i].signum()).abs() < 1e-6 * lr, "{name}[{i}]: {moved} vs {lr}");
        }
    }
}

#[test]
fn schedules_follow_their_formulas() {
    assert_eq!(Schedule::Constant.factor(1000), 1.0);
    assert!((Schedule::Exponential { gamma: 0.99 }.factor(100) - 0.99f64.powi(100)).abs() < 1e-15);
    let e = Schedule::ExponentialTo { final_factor: 0.01, steps: 100 };
    assert!((e.factor(50) - 0.1).abs() < 1e-15);
    assert!((e.factor(1000) - 0.01).abs() < 1e-15);
    let cos = Schedule::Cosine { steps: 100, floor: 0.1 };
    assert_eq!(cos.factor(0), 1.0);
    assert!((cos.factor(50) - 0.55).abs() < 1e-15);
    assert!((cos.factor(100) - 0.1).abs() < 1e-15 && (cos.factor(500) - 0.1).abs() < 1e-15);
    let (adam, ..) = problem(1);
    assert!((adam.current_lr("mean").unwrap() - 0.02).abs() < 1e-15);
}

#[test]
fn retain_keeps_the_moments_of_surviving_lobes() {
    let n = 6;
    let (mut adam, mut params, a, c) = problem(n);
    run(&mut adam, &mut params, &a, &c, 7);
    let before = adam.clone();
    let old_params = params.clone();
    let keep = [true, false, true, true, false, true];
    adam.retain_lobes(&keep, &mut params).unwrap();
    assert_eq!(adam.lobe_count(), Some(4));
    assert_eq!(adam.len(), params.len());
    let survivors: Vec<usize> = (0..n).filter(|i| keep[*i]).collect();
    for group in before.groups() {
        let old = before.group_range(&group.name).unwrap();
        let new = adam.group_range(&group.name).unwrap();
        let s = group.lobe_stride;
        let old_index: Vec<usize> = if s == 0 {
            old.clone().collect()
        } else {
            survivors.iter().flat_map(|l| (0..s).map(move |k| old.start + l * s + k)).collect()
        };
        for (new_i, old_i) in new.zip(old_index) {
            assert_eq!(adam.moments().0[new_i], before.moments().0[old_i]);
            assert_eq!(adam.moments().1[new_i], before.moments().1[old_i]);
            assert_eq!(params[new_i], old_params[old_i]);
        }
    }
    assert_eq!(adam.steps(), 7);
}

#[test]
fn append_adds_zero_moments_and_the_given_values() {
    let (mut adam, mut params, a, c) = problem(3);
    run(&mut adam, &mut params, &a, &c, 5);
    let before = adam.clone();
    let old_params = params.clone();
    // Two new lobes: 2·1 weights, 2·3 means, 2·6 Cholesky values.
    let new: Vec<f64> = (0..20).map(|i| 100.0 + i as f64).collect();
    adam.append_lobes(&new, &mut params).unwrap();
    assert_eq!(adam.lobe_count(), Some(5));
    let mut cursor = 0;
    for group in before.groups() {
        let old = before.group_range(&group.name).unwrap();
        let now = adam.group_range(&group.name).unwrap();
        for k in 0..old.len() {
            assert_eq!(adam.moments().0[now.start + k], before.moments().0[old.start + k]);
            assert_eq!(params[now.start + k], old_params[old.start + k]);
        }
        for k in old.len()..now.len() {
            assert_eq!(adam.moments().0[now.start + k], 0.0);
            assert_eq!(adam.moments().1[now.start + k], 0.0);
            assert_eq!(params[now.start + k], new[cursor]);
            cursor += 1;
        }
    }
    assert_eq!(cursor, new.len());
    // The grown optimiser keeps stepping.
    let g = vec![0.1; adam.len()];
    adam.step(&mut params, &g).unwrap();
    assert!(params.iter().all(|p| p.is_finite()));
}

#[test]
fn bad_inputs_are_errors() {
    let cfg = AdamConfig::default();
    assert!(Adam::new(cfg, vec![]).is_err());
    assert!(Adam::new(AdamConfig { beta1: 1.0, ..cfg }, vec![ParamGroup::per_lobe("w", 0.1, 1, 2)]).is_err());
    let dup = vec![ParamGroup::per_lobe("w", 0.1, 1, 2), ParamGroup::per_lobe("w", 0.1, 1, 2)];
    assert!(Adam::new(cfg, dup).is_err());
    let disagree = vec![ParamGroup::per_lobe("w", 0.1, 1, 2), ParamGroup::per_lobe("m", 0.1, 2, 3)];
    assert!(Adam::new(cfg, disagree).is_err());
    let mut adam = Adam::new(cfg, vec![ParamGroup::per_lobe("w", 0.1, 2, 2)]).unwrap();
    let mut p = vec![0.0; 4];
    assert!(adam.step(&mut p, &[0.0; 3]).is_err());
    assert!(adam.step(&mut p, &[0.0, f64::NAN, 0.0, 0.0]).is_err());
    assert_eq!(adam.steps(), 0);
    assert!(adam.retain_lobes(&[true], &mut p).is_err());
    assert!(adam.append_lobes(&[1.0; 3], &mut p).is_err());
    assert!(adam.group_range("nope").is_err());
    assert!(adam.set_lr("w", f64::NAN).is_err());
}
