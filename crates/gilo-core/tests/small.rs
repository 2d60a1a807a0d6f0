//! The fixed-size spectral path (`gilo_core::small`) against the general path on random
//! spectral-scale operands (λ in 300–830 nm, σ 1–80 nm, mixed-sign weights): every `*_into`
//! agrees lobe for lobe, in the same order, to 1e-12 relative; short buffers, empty inputs and
//! distant lobes are handled; stochastic summation is unbiased and deterministic.

use gilo_core::hybrid::HybridOperator;
use gilo_core::small::{self, CmfLobe, Lobe1, Lobe2, SmallHybrid};
use gilo_core::synthetic::{Rng, spectral_bench_case};
use gilo_core::{CullPolicy, GiloError, Mixture, ops, stochastic};

const TOL: f64 = 1e-12;

/// A random spectrum: means in 300–830 nm, σ in 1–80 nm, weights in [−0.5, 1).
fn spectrum(rng: &mut Rng, n: usize) -> Mixture {
    let mut m = Mixture::new(1, 1).unwrap();
    for _ in 0..n {
        let s = rng.uniform(1.0, 80.0);
        m.push(&[rng.uniform(-0.5, 1.0)], &[rng.uniform(300.0, 830.0)], &[s * s]).unwrap();
    }
    m
}

/// A random 2-d kernel over (λo, λi): means in 300–830 nm, σ in 1–80 nm, correlation in ±0.9.
fn kernel(rng: &mut Rng, n: usize) -> Mixture {
    let mut m = Mixture::new_kernel(2, 1, 1).unwrap();
    for _ in 0..n {
        let (so, si) = (rng.uniform(1.0, 80.0), rng.uniform(1.0, 80.0));
        let c = rng.uniform(-0.9, 0.9) * so * si;
        let mean = [rng.uniform(300.0, 830.0), rng.uniform(300.0, 830.0)];
        m.push(&[rng.uniform(-0.5, 1.0)], &mean, &[so * so, c, c, si * si]).unwrap();
    }
    m
}

fn lobes1(m: &Mixture) -> Vec<Lobe1> {
    let mut v = Vec::new();
    small::lobes1_from_mixture(m, &mut v).unwrap();
    v
}

fn lobes2(m: &Mixture) -> Vec<Lobe2> {
    let mut v = Vec::new();
    small::lobes2_from_kernel(m, &mut v).unwrap();
    v
}

/// `|a − b| ≤ TOL · scale`, with `scale` the larger magnitude unless given.
fn close(a: f64, b: f64, scale: Option<f64>) -> bool {
    a.is_finite() && b.is_finite() && (a - b).abs() <= TOL * scale.unwrap_or(a.abs().max(b.abs()))
}

/// Lobe-for-lobe agreement of two same-dim, 1-channel mixtures; an off-diagonal covariance
/// entry is relative to `√(Σ00 Σ11)`.
fn assert_same(got: &Mixture, want: &Mixture, what: &str) {
    assert_eq!((got.len(), got.dim()), (want.len(), want.dim()), "{what}: shape");
    let d = got.dim();
    for (k, (g, w)) in got.lobes().zip(want.lobes()).enumerate() {
        let mut ok = close(g.weight[0], w.weight[0], None);
        ok &= g.mean.iter().zip(w.mean).all(|(a, b)| close(*a, *b, None));
        for r in 0..d {
            for c in 0..d {
                let scale = (w.cov[r * d + r] * w.cov[c * d + c]).sqrt();
                ok &= close(g.cov[r * d + c], w.cov[r * d + c], (r != c).then_some(scale));
            }
        }
        assert!(ok, "{what}: lobe {k}: small {g:?} vs general {w:?}");
    }
}

fn spectrum_of(l: &[Lobe1]) -> Mixture {
    small::mixture_from_lobes1(l).unwrap()
}

/// A random hybrid operator in both forms.
fn hybrid(rng: &mut Rng, n_off: usize, n_diag: usize) -> (HybridOperator, SmallHybrid) {
    let op = HybridOperator::new(kernel(rng, n_off), spectrum(rng, n_diag)).unwrap();
    let small = SmallHybrid::from_operator(&op).unwrap();
    (op, small)
}

#[test]
fn apply_transpose_and_product_match_ops() {
    let mut rng = Rng::new(1);
    let mut out = vec![Lobe1::default(); 64];
    for (nk, ng) in [(1, 1), (8, 4), (5, 7), (3, 1), (11, 3), (17, 2)] {
        let (k, g) = (kernel(&mut rng, nk), spectrum(&mut rng, ng));
        let (kl, gl) = (lobes2(&k), lobes1(&g));
        let n = small::apply_into(&kl, &gl, &mut out).unwrap();
        assert_same(&spectrum_of(&out[..n]), &ops::apply(&k, &g, &CullPolicy::NONE).unwrap().0, "apply");

        // Kᵀ as ops::apply of the kernel with its coordinates swapped.
        let mut swapped = Mixture::new_kernel(2, 1, 1).unwrap();
        for l in k.lobes() {
            swapped.push(l.weight, &[l.mean[1], l.mean[0]], &[l.cov[3], l.cov[2], l.cov[1], l.cov[0]]).unwrap();
        }
        let n = small::apply_transpose_into(&kl, &gl, &mut out).unwrap();
        let want = ops::apply(&swapped, &g, &CullPolicy::NONE).unwrap().0;
        assert_same(&spectrum_of(&out[..n]), &want, "apply_transpose");

        let a = spectrum(&mut rng, nk);
        let n = small::product_into(&lobes1(&a), &gl, &mut out).unwrap();
        assert_same(&spectrum_of(&out[..n]), &ops::product(&a, &g).unwrap(), "product");
    }
}

#[test]
fn hybrid_apply_and_transpose_match_hybrid_operator() {
    let mut rng = Rng::new(2);
    for (n_off, n_diag, ng) in [(8, 6, 4), (1, 0, 3), (0, 2, 2), (5, 3, 1), (12, 9, 2)] {
        let (op, sh) = hybrid(&mut rng, n_off, n_diag);
        let g = spectrum(&mut rng, ng);
        let mut out = vec![Lobe1::default(); sh.output_len(ng)];
        let n = small::hybrid_apply_into(&sh, &lobes1(&g), &mut out).unwrap();
        assert_eq!(n, out.len());
        assert_same(&spectrum_of(&out), &op.apply(&g).unwrap(), "hybrid apply");
        let n = small::hybrid_apply_transpose_into(&sh, &lobes1(&g), &mut out).unwrap();
        assert_eq!(n, out.len());
        assert_same(&spectrum_of(&out), &op.apply_transpose(&g).unwrap(), "hybrid transpose");
    }
}

#[test]
fn hybrid_compose_matches_hybrid_operator_and_parts() {
    let mut rng = Rng::new(3);
    for (a_off, a_diag, b_off, b_diag) in [(8, 6, 8, 6), (2, 0, 3, 4), (0, 3, 2, 1), (4, 2, 0, 0), (11, 9, 3, 10)] {
        let ((a, sa), (b, sb)) = (hybrid(&mut rng, a_off, a_diag), hybrid(&mut rng, b_off, b_diag));
        let (n_off, n_diag) = sa.compose_lens(&sb);
        let (mut off, mut diag) = (vec![Lobe2::default(); n_off], vec![Lobe1::default(); n_diag]);
        assert_eq!(small::hybrid_compose_into(&sa, &sb, &mut off, &mut diag).unwrap(), (n_off, n_diag));
        let want = a.compose(&b).unwrap();
        assert_same(&small::kernel_from_lobes2(&off).unwrap(), want.off(), "compose off-diagonal");
        assert_same(&spectrum_of(&diag), want.diag(), "compose diagonal");

        // The parts, in the documented order, against ops.
        let (k1, r1, k2, r2) = (a.off(), a.diag(), b.off(), b.diag());
        let mut parts = ops::compose(k1, k2, &CullPolicy::NONE).unwrap().0;
        parts.extend_from(&ops::partial_product(k2, &[0], r1).unwrap()).unwrap();
        parts.extend_from(&ops::partial_product(k1, &[1], r2).unwrap()).unwrap();
        assert_same(&small::kernel_from_lobes2(&off).unwrap(), &parts, "compose parts");
    }
}

#[test]
fn inner_and_inner3_match_inner_product() {
    let mut rng = Rng::new(4);
    for (na, nb) in [(1, 1), (7, 5), (3, 9), (13, 4), (17, 1)] {
        let (a, b) = (spectrum(&mut rng, na), spectrum(&mut rng, nb));
        let got = small::inner(&lobes1(&a), &lobes1(&b));
        assert!(close(got, ops::inner_product(&a, &b).unwrap()[0], None), "inner {got}");

        let mut cmf = Mixture::new(1, 3).unwrap();
        for l in a.lobes() {
            cmf.push(&[l.weight[0], rng.uniform(0.0, 1.0), rng.uniform(-0.2, 1.0)], l.mean, l.cov).unwrap();
        }
        let mut cl: Vec<CmfLobe> = Vec::new();
        small::cmf_lobes_from_mixture(&cmf, &mut cl).unwrap();
        let (got, want) = (small::inner3(&cl, &lobes1(&b)), ops::inner_product(&cmf, &b).unwrap());
        assert!(got.iter().zip(&want).all(|(g, w)| close(*g, *w, None)), "inner3 {got:?} vs {want:?}");
    }
    assert_eq!(small::inner(&[], &lobes1(&spectrum(&mut rng, 3))), 0.0);
    assert_eq!(small::inner3(&[], &[]), [0.0; 3]);
}

#[test]
fn conversions_round_trip_and_check_shapes() {
    let mut rng = Rng::new(5);
    let (op, sh) = hybrid(&mut rng, 4, 3);
    assert_eq!(SmallHybrid::from_parts(op.off(), op.diag()).unwrap(), sh);
    let (off, diag) = sh.to_parts().unwrap();
    assert_eq!((&off, &diag), (op.off(), op.diag()));
    assert_eq!(sh.output_len(5), 35);
    assert_eq!(sh.compose_lens(&sh), (16 + 12 + 12, 9));

    let three = Mixture::new(1, 3).unwrap();
    assert!(matches!(SmallHybrid::from_parts(op.off(), &three), Err(GiloError::Channels(3, 1))));
    assert!(matches!(SmallHybrid::from_parts(op.diag(), op.diag()), Err(GiloError::Dimension(_))));
    assert!(matches!(SmallHybrid::from_parts(op.off(), op.off()), Err(GiloError::Dimension(_))));
    let mut bad = Mixture::new(1, 1).unwrap();
    bad.push(&[1.0], &[500.0], &[-1.0]).unwrap();
    assert!(matches!(SmallHybrid::from_parts(op.off(), &bad), Err(GiloError::NotSpd { .. })));
    let mut v = Vec::new();
    assert!(small::cmf_lobes_from_mixture(op.diag(), &mut v).is_err());
}

#[test]
fn short_buffers_are_errors_and_empty_inputs_give_nothing() {
    let mut rng = Rng::new(6);
    let (_, sh) = hybrid(&mut rng, 3, 2);
    let g = lobes1(&spectrum(&mut rng, 2));
    let sentinel = Lobe1 { weight: 7.0, mean: 7.0, var: 7.0 };
    let mut out = vec![sentinel; sh.output_len(2) - 1];
    let short = |r: Result<usize, GiloError>| matches!(r, Err(GiloError::InvalidArgument(_)));
    assert!(short(small::apply_into(&sh.off, &g, &mut out[..5])));
    assert!(short(small::apply_transpose_into(&sh.off, &g, &mut out[..5])));
    assert!(short(small::product_into(&sh.diag, &g, &mut out[..3])));
    assert!(short(small::hybrid_apply_into(&sh, &g, &mut out)));
    assert!(short(small::hybrid_apply_transpose_into(&sh, &g, &mut out)));
    assert!(short(small::sample_hybrid_apply_into(&sh, &g, 4, &mut rng, &mut out[..3])));
    assert!(out.iter().all(|l| *l == sentinel), "a refused call wrote to the buffer");
    let (n_off, n_diag) = sh.compose_lens(&sh);
    let (mut off, mut diag) = (vec![Lobe2::default(); n_off], vec![Lobe1::default(); n_diag]);
    assert!(small::hybrid_compose_into(&sh, &sh, &mut off[..n_off - 1], &mut diag).is_err());
    assert!(small::hybrid_compose_into(&sh, &sh, &mut off, &mut diag[..n_diag - 1]).is_err());

    let empty = SmallHybrid::default();
    assert_eq!(small::apply_into(&[], &g, &mut []).unwrap(), 0);
    assert_eq!(small::apply_into(&sh.off, &[], &mut []).unwrap(), 0);
    assert_eq!(small::product_into(&[], &[], &mut []).unwrap(), 0);
    assert_eq!(small::hybrid_apply_into(&empty, &g, &mut []).unwrap(), 0);
    assert_eq!(small::hybrid_apply_into(&sh, &[], &mut []).unwrap(), 0);
    assert_eq!(small::hybrid_compose_into(&empty, &sh, &mut [], &mut []).unwrap(), (0, 0));
    assert_eq!(small::sample_hybrid_apply_into(&sh, &[], 4, &mut rng, &mut out).unwrap(), 0);
    assert_eq!(small::sample_hybrid_apply_into(&sh, &g, 0, &mut rng, &mut []).unwrap(), 0);
    let dark: Vec<Lobe1> = g.iter().map(|l| Lobe1 { weight: 0.0, ..*l }).collect();
    assert_eq!(small::sample_hybrid_apply_into(&sh, &dark, 4, &mut rng, &mut out).unwrap(), 0);
}

#[test]
fn distant_and_degenerate_pairs() {
    // A narrow kernel lobe and a narrow input 1e5 σ apart: exactly zero mass, finite moments.
    let k = [Lobe2 { weight: 1.0, mean: [400.0, 300.0], cov: [1e-8, 5e-9, 1e-8] }];
    let g = [Lobe1 { weight: -2.0, mean: 830.0, var: 1e-8 }];
    let sh = SmallHybrid { off: k.to_vec(), diag: vec![Lobe1 { weight: 0.5, mean: 300.0, var: 1e-8 }] };
    let mut out = [Lobe1::default(); 2];
    assert_eq!(small::hybrid_apply_into(&sh, &g, &mut out).unwrap(), 2);
    assert_eq!(small::hybrid_apply_transpose_into(&sh, &g, &mut out).unwrap(), 2);
    for l in out {
        assert!(l.weight == 0.0 && l.mean.is_finite() && l.var.is_finite(), "{l:?}");
    }
    let (mut off, mut diag) = ([Lobe2::default(); 3], [Lobe1::default(); 1]);
    small::hybrid_compose_into(&sh, &SmallHybrid { off: vec![], diag: g.to_vec() }, &mut off, &mut diag).unwrap();
    assert!(diag[0].weight == 0.0 && diag[0].mean.is_finite() && diag[0].var.is_finite());
    assert_eq!(small::inner(&g, &sh.diag), 0.0);
    assert_eq!(small::sample_hybrid_apply_into(&sh, &g, 2, &mut Rng::new(1), &mut out).unwrap(), 0);

    // Zero key variances on both sides: not SPD, an error rather than NaN or a panic.
    let point = [Lobe1 { weight: 1.0, mean: 500.0, var: 0.0 }];
    assert!(matches!(small::product_into(&point, &point, &mut out), Err(GiloError::NotSpd { .. })));
    assert!(small::inner(&point, &point).is_nan());
}

/// `∫ c(λ) u(λ) dλ` per draw of the `n = 4` estimate, against the exact apply.
#[test]
fn sampling_is_unbiased_and_deterministic() {
    let mut rng = Rng::new(7);
    let (off, diag, input) = spectral_bench_case(&mut rng).unwrap();
    let op = HybridOperator::new(off, diag).unwrap();
    let sh = SmallHybrid::from_operator(&op).unwrap();
    let g = lobes1(&input);
    // A ȳ-like weighting: a broad lobe at 555 nm plus a weak negative one.
    let cmf =
        [Lobe1 { weight: 100.0, mean: 555.0, var: 45.0 * 45.0 }, Lobe1 { weight: -10.0, mean: 450.0, var: 400.0 }];
    let mut full = vec![Lobe1::default(); sh.output_len(g.len())];
    small::hybrid_apply_into(&sh, &g, &mut full).unwrap();
    let exact = small::inner(&cmf, &full);
    assert!(close(exact, ops::inner_product(&spectrum_of(&cmf), &op.apply(&input).unwrap()).unwrap()[0], None));

    let (draws, mut out) = (100_000, [Lobe1::default(); 4]);
    let (mut sum, mut sum2) = (0.0, 0.0);
    let mut srng = Rng::new(11);
    for _ in 0..draws {
        assert_eq!(small::sample_hybrid_apply_into(&sh, &g, 4, &mut srng, &mut out).unwrap(), 4);
        let x = small::inner(&cmf, &out);
        sum += x;
        sum2 += x * x;
    }
    let mean = sum / draws as f64;
    let se = ((sum2 / draws as f64 - mean * mean) / (draws - 1) as f64).sqrt();
    assert!(se > 0.0 && (mean - exact).abs() <= 4.0 * se, "mean {mean} vs exact {exact}, se {se}");

    let run = |seed| {
        let mut o = [Lobe1::default(); 4];
        small::sample_hybrid_apply_into(&sh, &g, 4, &mut Rng::new(seed), &mut o).unwrap();
        o
    };
    assert_eq!(run(3), run(3));
    assert_ne!(run(3), run(4));
}

/// For one generator state the small sampler draws the same lobes as the general one.
#[test]
fn sampling_matches_general_sampler() {
    let mut rng = Rng::new(8);
    for (n_off, n_diag, ng, n) in [(8, 6, 4, 4), (3, 0, 2, 16), (0, 4, 3, 5), (5, 5, 1, 1), (10, 9, 3, 7)] {
        let (op, sh) = hybrid(&mut rng, n_off, n_diag);
        let g = spectrum(&mut rng, ng);
        let seed = rng.next_u64();
        let want = stochastic::sample_hybrid_apply(&op, &g, n, &mut Rng::new(seed)).unwrap();
        let mut out = vec![Lobe1::default(); n];
        let (mut r, gl) = (Rng::new(seed), lobes1(&g));
        let k = small::sample_hybrid_apply_into(&sh, &gl, n, &mut r, &mut out).unwrap();
        assert_same(&spectrum_of(&out[..k]), &want, "sample");
    }
}
