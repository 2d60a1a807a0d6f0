//! Central finite differences (f64) of the whole chain parameters → mixture → slice → scalar,
//! for conditioning on every choice of coordinates in dims 2–4, and for marginals.

use gilo_core::Mixture;
use gilo_core::synthetic::{self, Rng};
use gilo_fit::params::{MixtureGrad, Params};
use gilo_fit::slice::{SliceSpec, slice_backward, slice_forward};

fn random_mixture(rng: &mut Rng, n: usize, d: usize, c: usize) -> Mixture {
    synthetic::random_mixture(rng, n, d, c, 0.2, 0.8).unwrap()
}

/// A scalar of the sliced mixture with random fixed upstream coefficients, and its gradient.
struct Probe {
    gw: Vec<f64>,
    gmu: Vec<f64>,
    gcov: Vec<f64>,
}

impl Probe {
    fn new(rng: &mut Rng, n: usize, f: usize, c: usize) -> Self {
        let mut gcov = vec![0.0; n * f * f];
        for i in 0..n {
            for r in 0..f {
                for k in 0..=r {
                    let v = rng.uniform(-1.0, 1.0);
                    gcov[i * f * f + r * f + k] = v;
                    gcov[i * f * f + k * f + r] = v;
                }
            }
        }
        Self {
            gw: (0..n * c).map(|_| rng.uniform(-1.0, 1.0)).collect(),
            gmu: (0..n * f).map(|_| rng.uniform(-1.0, 1.0)).collect(),
            gcov,
        }
    }

    fn value(&self, s: &Mixture) -> f64 {
        let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
        dot(&self.gw, s.weights()) + dot(&self.gmu, s.means()) + dot(&self.gcov, s.covs())
    }

    fn grad(&self) -> MixtureGrad {
        MixtureGrad { weight: self.gw.clone(), mean: self.gmu.clone(), cov: self.gcov.clone() }
    }
}

fn check(m: &Mixture, spec: &SliceSpec, rng: &mut Rng) {
    let params = Params::from_mixture(m).unwrap();
    let (sliced, cache) = slice_forward(m, spec).unwrap();
    let probe = Probe::new(rng, sliced.len(), spec.keep.len(), m.channels());
    let g_mix = slice_backward(m, &cache, &probe.grad()).unwrap();
    let analytic = params.backward(&g_mix);
    let f = |p: &Params| probe.value(&slice_forward(&p.to_mixture().unwrap(), spec).unwrap().0);
    assert!(probe.value(&sliced).is_finite());
    let h = 1e-6;
    let mut worst: f64 = 0.0;
    for (e, a) in analytic.iter().enumerate() {
        let (mut plus, mut minus) = (params.clone(), params.clone());
        plus.data[e] += h;
        minus.data[e] -= h;
        let numeric = (f(&plus) - f(&minus)) / (2.0 * h);
        let err = (numeric - a).abs() / (1.0 + numeric.abs());
        worst = worst.max(err);
    }
    assert!(worst < 1e-6, "spec {spec:?}: worst FD error {worst:e}");
}

#[test]
fn conditioning_backward_matches_finite_differences_for_every_split() {
    let mut rng = Rng::new(11);
    for d in 2..=4usize {
        let m = random_mixture(&mut rng, 3, d, 2);
        // Every non-empty proper subset of coordinates as the conditioned set.
        for mask in 1..(1u32 << d) - 1 {
            let fixed: Vec<usize> = (0..d).filter(|k| mask & (1 << k) != 0).collect();
            let values: Vec<f64> = fixed.iter().map(|_| rng.uniform(-0.6, 0.6)).collect();
            check(&m, &SliceSpec::condition(d, &fixed, &values).unwrap(), &mut rng);
        }
    }
}

#[test]
fn periodic_conditioning_backward_matches_finite_differences() {
    let mut rng = Rng::new(15);
    for d in 2..=4usize {
        let m = random_mixture(&mut rng, 3, d, 2);
        for fixed in 0..d {
            let spec = SliceSpec::condition(d, &[fixed], &[rng.uniform(-0.6, 0.6)]).unwrap().periodic(1.0).unwrap();
            let (sliced, _) = slice_forward(&m, &spec).unwrap();
            assert_eq!(sliced.len(), 3 * m.len(), "every image of these wide lobes is significant");
            check(&m, &spec, &mut rng);
        }
    }
}

#[test]
fn periodic_slice_is_the_sum_of_shifted_slices() {
    let mut rng = Rng::new(16);
    let mut m = random_mixture(&mut rng, 4, 3, 1);
    // A narrow lobe far from the wrap: its images are dropped as negligible.
    m.push(&[1.0], &[0.0, 0.0, 0.5], &[0.1, 0.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 1e-3]).unwrap();
    let v = 0.45;
    let spec = SliceSpec::condition(3, &[2], &[v]).unwrap().periodic(1.0).unwrap();
    let (periodic, _) = slice_forward(&m, &spec).unwrap();
    assert_eq!(periodic.len(), 3 * 4 + 1);
    for p in [[0.1, -0.2], [-0.4, 0.3], [0.0, 0.0]] {
        let direct: f64 = [v - 1.0, v, v + 1.0]
            .iter()
            .map(|&z| slice_forward(&m, &SliceSpec::condition(3, &[2], &[z]).unwrap()).unwrap().0.eval(&p).unwrap()[0])
            .sum();
        let ours = periodic.eval(&p).unwrap()[0];
        assert!((ours - direct).abs() < 1e-12 * (1.0 + direct.abs()), "{ours} vs {direct}");
    }
    assert!(SliceSpec::condition(3, &[1, 2], &[0.0, 0.0]).unwrap().periodic(1.0).is_err());
    assert!(SliceSpec::condition(3, &[2], &[0.0]).unwrap().periodic(0.0).is_err());
}

#[test]
fn marginal_and_identity_backward_match_finite_differences() {
    let mut rng = Rng::new(12);
    for d in 2..=4usize {
        let m = random_mixture(&mut rng, 3, d, 1);
        check(&m, &SliceSpec::marginal(d, &[d - 1, 0]).unwrap(), &mut rng);
        check(&m, &SliceSpec::marginal(d, &(0..d).collect::<Vec<_>>()).unwrap(), &mut rng);
    }
}

#[test]
fn forward_matches_core_conditioning() {
    let mut rng = Rng::new(13);
    let m = random_mixture(&mut rng, 4, 3, 1);
    let (ours, _) = slice_forward(&m, &SliceSpec::condition(3, &[2], &[0.3]).unwrap()).unwrap();
    let core = gilo_core::ops::condition_on(&m, &[2], &[0.3]).unwrap();
    for (a, b) in ours
        .weights()
        .iter()
        .chain(ours.means())
        .chain(ours.covs())
        .zip(core.weights().iter().chain(core.means()).chain(core.covs()))
    {
        assert!((a - b).abs() < 1e-12 * (1.0 + b.abs()));
    }
}

#[test]
fn params_round_trip_and_resize() {
    let mut rng = Rng::new(14);
    let m = random_mixture(&mut rng, 5, 3, 2);
    let p = Params::from_mixture(&m).unwrap();
    let back = p.to_mixture().unwrap();
    for (a, b) in back.covs().iter().zip(m.covs()) {
        assert!((a - b).abs() < 1e-12);
    }
    let mut q = p.clone();
    q.retain(&[true, false, true, false, true]);
    assert_eq!(q.len(), 3);
    let mq = q.to_mixture().unwrap();
    assert_eq!(mq.lobe(1).mean, back.lobe(2).mean);
    q.append(&p).unwrap();
    assert_eq!(q.len(), 8);
    assert_eq!(q.to_mixture().unwrap().lobe(3).weight, back.lobe(0).weight);
}

/// The folds of the square `[−0.6, 0.6]²`: half-turns about the edge midpoints and the
/// diagonal translations they compose to.
fn square_folding() -> gilo_fit::slice::Folding {
    use gilo_fit::slice::{Folding, PointMap};
    let reflect = |c: [f64; 2]| PointMap { sign: -1.0, offset: vec![2.0 * c[0], 2.0 * c[1]] };
    let shift = |o: [f64; 2]| PointMap { sign: 1.0, offset: o.to_vec() };
    let maps = vec![
        reflect([0.6, 0.0]),
        reflect([-0.6, 0.0]),
        reflect([0.0, 0.6]),
        reflect([0.0, -0.6]),
        shift([1.2, 1.2]),
        shift([-1.2, -1.2]),
    ];
    Folding { maps, window: vec![[-0.6, 0.6]; 2] }
}

#[test]
fn folded_slice_backward_matches_finite_differences() {
    let mut rng = Rng::new(17);
    for d in 2..=3usize {
        let m = random_mixture(&mut rng, 3, d, 2);
        let spec = if d == 2 {
            SliceSpec::marginal(2, &[0, 1]).unwrap()
        } else {
            SliceSpec::condition(3, &[1], &[rng.uniform(-0.3, 0.3)]).unwrap()
        };
        let spec = spec.folded(square_folding()).unwrap();
        let (sliced, _) = slice_forward(&m, &spec).unwrap();
        assert!(sliced.len() > m.len(), "these wide lobes have images in the window");
        check(&m, &spec, &mut rng);
    }
}

#[test]
fn folded_slice_holds_each_lobe_and_its_images_and_drops_far_ones() {
    let mut m = Mixture::new(2, 1).unwrap();
    // Near the right edge: images across it (−x + (1.2, 0)) and nowhere else.
    m.push(&[1.0], &[0.55, 0.1], &[1e-3, 0.0, 0.0, 1e-3]).unwrap();
    let spec = SliceSpec::marginal(2, &[0, 1]).unwrap().folded(square_folding()).unwrap();
    let (folded, _) = slice_forward(&m, &spec).unwrap();
    assert_eq!(folded.len(), 2);
    assert_eq!(folded.lobe(1).mean, &[1.2 - 0.55, -0.1]);
    let bad = gilo_fit::slice::Folding { maps: vec![], window: vec![[0.0, 1.0]] };
    assert!(SliceSpec::marginal(2, &[0, 1]).unwrap().folded(bad).is_err());
}

#[test]
fn prt_slice_kinds_backward_match_finite_differences() {
    // PRT's 4D kernel K(u, v, s, t): direction slices fix (s, t) and keep the lightmap (u, v);
    // vertex slices fix (u, v) and keep (s, t) with the square's edges folded.
    let mut rng = Rng::new(23);
    let m = random_mixture(&mut rng, 4, 4, 3);
    let direction = SliceSpec::condition(4, &[2, 3], &[0.55, -0.5]).unwrap();
    check(&m, &direction, &mut rng);
    let vertex = SliceSpec::condition(4, &[0, 1], &[0.1, -0.2]).unwrap().folded(square_folding()).unwrap();
    let (sliced, _) = slice_forward(&m, &vertex).unwrap();
    assert!(sliced.len() > m.len(), "these wide lobes have images in the window");
    check(&m, &vertex, &mut rng);
}
