//! The spectral hybrid operator (MATH.md §7) against dense quadrature on wavelength grids in nm,
//! its algebra (transpose, composition, forward vs backward colour), its hard cases, and its
//! files.

mod common;
use common::*;
use gilo_core::hybrid::HybridOperator;
use gilo_core::io::{HYBRID_TAG, read_hybrid, read_mixture, write_hybrid, write_mixture};
use gilo_core::{GiloError, Mixture, ops};

/// The 1-d quadrature step (nm).
const H: f64 = 0.1;

/// 40 evaluation wavelengths across 300–830 nm.
fn points() -> Vec<f64> {
    (0..40).map(|k| 300.0 + 530.0 * k as f64 / 39.0).collect()
}

/// `u(p) = Σ_q K_off(p, x_q) g(x_q) h + r(p) g(p)` per channel on the grid `xs`: the hybrid
/// apply by dense quadrature, from point evaluations only. `transpose` integrates over λo instead.
fn quad_apply(op: &HybridOperator, g: &Mixture, ps: &[f64], xs: &[f64], transpose: bool) -> Vec<f64> {
    let c = op.channels().max(g.channels());
    let gx = values(g, xs);
    let (gp, rp) = (values(g, ps), values(op.diag(), ps));
    let kev = op.off().evaluator().unwrap();
    let mut k = vec![0.0; op.off().channels()];
    let mut out = Vec::new();
    for (pi, &p) in ps.iter().enumerate() {
        let mut s = vec![0.0; c];
        for (q, &x) in xs.iter().enumerate() {
            kev.eval_into(&if transpose { [x, p] } else { [p, x] }, &mut k).unwrap();
            for (ch_, acc) in s.iter_mut().enumerate() {
                *acc += ch(&k, ch_) * ch(&gx[q], ch_);
            }
        }
        out.extend(s.iter().enumerate().map(|(ch_, acc)| acc * H + ch(&rp[pi], ch_) * ch(&gp[pi], ch_)));
    }
    out
}

fn sample_ops() -> Vec<HybridOperator> {
    let mut rng = Rng::new(11);
    vec![operator(&mut rng, 6, 4, (1, 1)), operator(&mut rng, 5, 3, (1, 3))]
}

#[test]
fn apply_matches_dense_quadrature() {
    let mut rng = Rng::new(12);
    for op in sample_ops() {
        let g = input(&mut rng, 4, 1);
        assert!(op.off().weights().iter().chain(op.diag().weights()).chain(g.weights()).any(|w| *w < 0.0));
        let u = op.apply(&g).unwrap();
        assert_eq!((u.dim(), u.out_dim(), u.channels()), (1, None, op.channels()));
        assert!(u.meta.is_empty(), "no culling statistics in the result: {:?}", u.meta);
        // Off-part lobes first, then the diagonal product's.
        assert_eq!(u.len(), (op.off().len() + op.diag().len()) * g.len());
        let tail = ops::product(op.diag(), &g).unwrap();
        let first_diag = op.off().len() * g.len();
        for (k, l) in tail.lobes().enumerate() {
            assert_eq!(u.lobe(first_diag + k).mean, l.mean);
        }
        let ps = points();
        let xs = grid(&[op.off(), op.diag(), &g], H);
        let quad = quad_apply(&op, &g, &ps, &xs, false);
        assert_close(&sampled(&u, &ps, op.channels()), &quad, max_abs(&quad), 1e-9, "apply vs quadrature");
    }
}

#[test]
fn apply_transpose_matches_quadrature_and_is_the_adjoint() {
    let mut rng = Rng::new(13);
    for op in sample_ops() {
        let (g, w) = (input(&mut rng, 3, 1), input(&mut rng, 3, 1));
        assert_eq!(op.transpose().transpose(), op);
        let v = op.apply_transpose(&w).unwrap();
        let ps = points();
        let xs = grid(&[op.off(), op.diag(), &w], H);
        let quad = quad_apply(&op, &w, &ps, &xs, true);
        assert_close(&sampled(&v, &ps, op.channels()), &quad, max_abs(&quad), 1e-9, "apply_transpose vs quadrature");

        // ⟨w, K g⟩ = ⟨Kᵀ w, g⟩, and both against a dense double sum: a 1 nm grid in 2-d (every
        // integrand there is wider than 2 nm, so the rule is exact to rounding) plus the 0.1 nm
        // 1-d sum of the diagonal term.
        let fwd = ops::inner_product(&w, &op.apply(&g).unwrap()).unwrap();
        let bwd = ops::inner_product(&v, &g).unwrap();
        assert_close(&fwd, &bwd, max_abs(&fwd), 1e-12, "adjoint");
        const H2: f64 = 1.0;
        let x2 = grid(&[op.off(), &g, &w], H2);
        let (wx, gx) = (values(&w, &x2), values(&g, &x2));
        let kev = op.off().evaluator().unwrap();
        let (mut k, mut dense, mut scale) = (vec![0.0; op.off().channels()], vec![0.0; op.channels()], 0.0);
        for (o, &lo) in x2.iter().enumerate() {
            for (i, &li) in x2.iter().enumerate() {
                kev.eval_into(&[lo, li], &mut k).unwrap();
                for (c, d) in dense.iter_mut().enumerate() {
                    let t = wx[o][0] * ch(&k, c) * gx[i][0] * H2 * H2;
                    *d += t;
                    scale += t.abs();
                }
            }
        }
        let x1 = grid(&[op.diag(), &g, &w], H);
        let (wx, gx, rx) = (values(&w, &x1), values(&g, &x1), values(op.diag(), &x1));
        for (c, d) in dense.iter_mut().enumerate() {
            for q in 0..x1.len() {
                let t = wx[q][0] * ch(&rx[q], c) * gx[q][0] * H;
                *d += t;
                scale += t.abs();
            }
        }
        assert_close(&fwd, &dense, scale, 1e-9, "⟨w, K g⟩ vs dense quadrature");
    }
}

#[test]
fn compose_matches_sequential_application_and_the_dense_composed_kernel() {
    let mut rng = Rng::new(14);
    let cases = [
        (operator(&mut rng, 6, 4, (1, 1)), operator(&mut rng, 5, 4, (1, 1))),
        (operator(&mut rng, 4, 3, (1, 3)), operator(&mut rng, 3, 2, (1, 1))),
    ];
    for (a, b) in &cases {
        let c = a.compose(b).unwrap();
        let (n1, m1, n2, m2) = (a.off().len(), a.diag().len(), b.off().len(), b.diag().len());
        assert_eq!(c.off().len(), n1 * n2 + m1 * n2 + n1 * m2);
        assert_eq!(c.diag().len(), m1 * m2);
        assert!(c.off().meta.is_empty() && c.diag().meta.is_empty());
        let channels = a.channels().max(b.channels());
        assert_eq!(c.channels(), channels);

        let g = input(&mut rng, 4, 1);
        let ps = points();
        let composed = sampled(&c.apply(&g).unwrap(), &ps, channels);
        let sequential = sampled(&a.apply(&b.apply(&g).unwrap()).unwrap(), &ps, channels);
        assert_close(&composed, &sequential, max_abs(&sequential), 1e-10, "compose vs sequential");
        let cmf = cmf();
        let xc = ops::inner_product(&cmf, &c.apply(&g).unwrap()).unwrap();
        let xs_ = ops::inner_product(&cmf, &a.apply(&b.apply(&g).unwrap()).unwrap()).unwrap();
        assert_close(&xc, &xs_, max_abs(&xs_), 1e-10, "colour of compose vs sequential");

        // K12(p, s) = Σ_q K1(p, x_q) K2(x_q, s) h + r1(p) K2(p, s) + K1(p, s) r2(s); diag r1 r2.
        let xs = grid(&[a.off(), b.off()], H);
        let at: Vec<f64> = (0..12).map(|k| 320.0 + 480.0 * k as f64 / 11.0).collect();
        let (k1, k2) = (a.off().evaluator().unwrap(), b.off().evaluator().unwrap());
        let eval2 = |ev: &gilo_core::Evaluator<'_>, n: usize, x: f64, y: f64| {
            let mut out = vec![0.0; n];
            ev.eval_into(&[x, y], &mut out).unwrap();
            out
        };
        let (c1, c2) = (a.off().channels(), b.off().channels());
        let k1_rows: Vec<Vec<Vec<f64>>> =
            at.iter().map(|&p| xs.iter().map(|&x| eval2(&k1, c1, p, x)).collect()).collect();
        let k2_cols: Vec<Vec<Vec<f64>>> =
            at.iter().map(|&s| xs.iter().map(|&x| eval2(&k2, c2, x, s)).collect()).collect();
        let (r1, r2) = (values(a.diag(), &at), values(b.diag(), &at));
        let (mut quad, mut got) = (Vec::new(), Vec::new());
        for (pi, &p) in at.iter().enumerate() {
            for (si, &s) in at.iter().enumerate() {
                let v = c.off().eval(&[p, s]).unwrap();
                let (k1ps, k2ps) = (eval2(&k1, c1, p, s), eval2(&k2, c2, p, s));
                for ch_ in 0..channels {
                    let integral: f64 =
                        k1_rows[pi].iter().zip(&k2_cols[si]).map(|(x, y)| ch(x, ch_) * ch(y, ch_)).sum::<f64>() * H;
                    quad.push(integral + ch(&r1[pi], ch_) * ch(&k2ps, ch_) + ch(&k1ps, ch_) * ch(&r2[si], ch_));
                    got.push(ch(&v, ch_));
                }
            }
        }
        assert_close(&got, &quad, max_abs(&quad), 1e-9, "composed off-diagonal kernel vs quadrature");
        let diag_quad: Vec<f64> = (0..at.len())
            .flat_map(|k| (0..c.diag().channels()).map(move |ch_| (k, ch_)))
            .map(|(k, ch_)| ch(&r1[k], ch_) * ch(&r2[k], ch_))
            .collect();
        let diag_got = sampled(c.diag(), &at, c.diag().channels());
        assert_close(&diag_got, &diag_quad, max_abs(&diag_quad), 1e-12, "composed diagonal vs r1 r2");
    }
}

#[test]
fn colour_integral_is_the_inner_product() {
    let mut rng = Rng::new(15);
    let op = operator(&mut rng, 6, 4, (1, 1));
    let g = input(&mut rng, 4, 1);
    let u = op.apply(&g).unwrap();
    let cmf = cmf();
    let xyz = ops::inner_product(&cmf, &u).unwrap();
    assert_eq!(xyz.len(), 3);
    let xs = grid(&[&cmf, &u], H);
    let (cx, ux) = (values(&cmf, &xs), values(&u, &xs));
    let quad: Vec<f64> = (0..3).map(|c| cx.iter().zip(&ux).map(|(a, b)| a[c] * b[0]).sum::<f64>() * H).collect();
    let scale: f64 = cx.iter().zip(&ux).map(|(a, b)| a.iter().map(|v| (v * b[0]).abs()).sum::<f64>()).sum::<f64>() * H;
    assert_close(&xyz, &quad, scale, 1e-10, "XYZ vs quadrature");
    // An empty spectrum integrates to zeros.
    assert_eq!(ops::inner_product(&cmf, &Mixture::new(1, 1).unwrap()).unwrap(), vec![0.0; 3]);
}

#[test]
fn forward_and_backward_colour_agree() {
    let mut rng = Rng::new(16);
    let (k1, k2, k3) =
        (operator(&mut rng, 5, 3, (1, 1)), operator(&mut rng, 4, 3, (1, 1)), operator(&mut rng, 4, 2, (1, 1)));
    let g = input(&mut rng, 3, 1);
    let cmf = cmf();
    let k123 = k1.compose(&k2.compose(&k3).unwrap()).unwrap();
    let k123_left = k1.compose(&k2).unwrap().compose(&k3).unwrap();
    let composed = ops::inner_product(&cmf, &k123.apply(&g).unwrap()).unwrap();
    let left = ops::inner_product(&cmf, &k123_left.apply(&g).unwrap()).unwrap();
    let sequential = ops::inner_product(&cmf, &k1.apply(&k2.apply(&k3.apply(&g).unwrap()).unwrap()).unwrap()).unwrap();
    let importance = k3.apply_transpose(&k2.apply_transpose(&k1.apply_transpose(&cmf).unwrap()).unwrap()).unwrap();
    assert_eq!(importance.channels(), 3);
    let backward = ops::inner_product(&importance, &g).unwrap();
    let scale = max_abs(&sequential);
    assert!(scale > 0.0);
    assert_close(&composed, &sequential, scale, 1e-10, "FWD composed vs FWD sequential");
    assert_close(&left, &sequential, scale, 1e-10, "(K1∘K2)∘K3 vs K1∘(K2∘K3)");
    assert_close(&backward, &sequential, scale, 1e-10, "BWD vs FWD");
}

#[test]
fn empty_parts_work_everywhere() {
    let mut rng = Rng::new(17);
    let (a, g) = (operator(&mut rng, 4, 3, (1, 1)), input(&mut rng, 3, 1));
    let zero = HybridOperator::empty(1).unwrap();
    assert_eq!((zero.channels(), zero.float_count()), (1, 0));
    for u in
        [zero.apply(&g).unwrap(), zero.apply_transpose(&g).unwrap(), a.apply(&Mixture::new(1, 1).unwrap()).unwrap()]
    {
        assert!(u.is_empty() && u.dim() == 1);
    }
    for c in [zero.compose(&a).unwrap(), a.compose(&zero).unwrap(), zero.compose(&zero).unwrap()] {
        assert!(c.off().is_empty() && c.diag().is_empty());
        assert_eq!(c.off().out_dim(), Some(1));
    }
    assert_eq!(zero.transpose(), zero);

    // Only a diagonal: u = r g pointwise, and composition multiplies the diagonals.
    let (r1, r2) = (diag(&mut rng, 3, 1), diag(&mut rng, 2, 1));
    let d1 = HybridOperator::identity_like(r1.clone()).unwrap();
    let ps = points();
    let rg: Vec<f64> = values(&r1, &ps).iter().zip(values(&g, &ps)).map(|(r, g)| r[0] * g[0]).collect();
    assert_close(&sampled(&d1.apply(&g).unwrap(), &ps, 1), &rg, max_abs(&rg), 1e-12, "diagonal-only apply");
    let d12 = d1.compose(&HybridOperator::identity_like(r2.clone()).unwrap()).unwrap();
    assert!(d12.off().is_empty());
    assert_eq!(d12.diag(), &ops::product(&r1, &r2).unwrap());

    // Only an off-diagonal kernel, and an off-only operator composed with a diagonal-only one.
    let off_only = HybridOperator::new(a.off().clone(), Mixture::new(1, 1).unwrap()).unwrap();
    let xs = grid(&[off_only.off(), &g], H);
    let quad = quad_apply(&off_only, &g, &ps, &xs, false);
    assert_close(&sampled(&off_only.apply(&g).unwrap(), &ps, 1), &quad, max_abs(&quad), 1e-9, "off-only apply");
    let mixed = off_only.compose(&d1).unwrap();
    assert_eq!((mixed.off().len(), mixed.diag().len()), (a.off().len() * r1.len(), 0));
    let seq = sampled(&off_only.apply(&d1.apply(&g).unwrap()).unwrap(), &ps, 1);
    assert_close(&sampled(&mixed.apply(&g).unwrap(), &ps, 1), &seq, max_abs(&seq), 1e-10, "off ∘ diag");

    // The memory measure counts 5 + C floats per 2-d lobe and 2 + C per 1-d lobe.
    let wide = HybridOperator::new(a.off().clone(), diag(&mut rng, 2, 3)).unwrap();
    assert_eq!(wide.channels(), 3);
    assert_eq!(wide.float_count(), a.off().len() * 6 + 2 * 5);
    assert!(HybridOperator::new(off_kernel(&mut rng, 1, 2), diag(&mut rng, 1, 3)).is_err(), "2 vs 3 channels");
    assert!(HybridOperator::new(Mixture::new(2, 1).unwrap(), r1.clone()).is_err(), "off must be a kernel");
    assert!(HybridOperator::new(a.off().clone(), Mixture::new(2, 1).unwrap()).is_err(), "diag must be 1-d");
}

#[test]
fn near_delta_diagonal_lobes() {
    let mut rng = Rng::new(18);
    let mut r = Mixture::new(1, 1).unwrap();
    for (w, mu) in [(0.8, 450.0), (-0.3, 555.5), (0.6, 700.25)] {
        r.push(&[w], &[mu], &[1e-6]).unwrap(); // σ = 1e-3 nm
    }
    let op = HybridOperator::new(off_kernel(&mut rng, 4, 1), r.clone()).unwrap();
    let g = input(&mut rng, 4, 1);
    let u = op.apply(&g).unwrap();
    assert!(u.weights().iter().chain(u.means()).chain(u.covs()).all(|v| v.is_finite()));
    // The diagonal part's mass per r lobe, against a local quadrature of r·g (h = 1e-6 nm).
    let first = op.off().len() * g.len();
    for (k, lobe) in r.lobes().enumerate() {
        let got: f64 = (0..g.len()).map(|j| u.lobe(first + j * r.len() + k).weight[0]).sum();
        let xs: Vec<f64> = (-10_000..=10_000).map(|s| lobe.mean[0] + s as f64 * 1e-6).collect();
        let single = {
            let mut m = Mixture::new(1, 1).unwrap();
            m.push(lobe.weight, lobe.mean, lobe.cov).unwrap();
            m
        };
        let quad: f64 = values(&single, &xs).iter().zip(values(&g, &xs)).map(|(a, b)| a[0] * b[0]).sum::<f64>() * 1e-6;
        assert!((got - quad).abs() <= 1e-9 * quad.abs().max(1e-300), "lobe {k}: {got} vs {quad}");
    }
    // Composition with near-δ diagonals on both sides, against sequential application.
    let mut r2 = r.clone();
    r2.means_mut().iter_mut().for_each(|m| *m += 2e-4);
    let b = HybridOperator::new(off_kernel(&mut rng, 3, 1), r2).unwrap();
    let c = op.compose(&b).unwrap();
    assert!(c.diag().covs().iter().all(|&v| v > 0.0 && v < 1e-6));
    let ps: Vec<f64> = points().into_iter().chain(r.means().iter().copied()).collect();
    let seq = sampled(&op.apply(&b.apply(&g).unwrap()).unwrap(), &ps, 1);
    assert_close(&sampled(&c.apply(&g).unwrap(), &ps, 1), &seq, max_abs(&seq), 1e-10, "near-δ compose");
    let cmf = cmf();
    let xc = ops::inner_product(&cmf, &c.apply(&g).unwrap()).unwrap();
    let xq = ops::inner_product(&cmf, &op.apply(&b.apply(&g).unwrap()).unwrap()).unwrap();
    assert_close(&xc, &xq, max_abs(&xq), 1e-10, "near-δ colour");
}

#[test]
fn distant_lobes_underflow_to_exact_zero() {
    let mut r = Mixture::new(1, 1).unwrap();
    r.push(&[-0.7], &[300.0], &[1e-6]).unwrap();
    let mut off = Mixture::new_kernel(2, 1, 1).unwrap();
    off.push(&[0.4], &[320.0, 300.0], &[1.0, 0.3, 0.3, 1.0]).unwrap();
    let op = HybridOperator::new(off, r).unwrap();
    let mut g = Mixture::new(1, 1).unwrap();
    g.push(&[1.0], &[830.0], &[9.0]).unwrap();
    let u = op.apply(&g).unwrap();
    assert_eq!(u.len(), 2);
    assert!(u.weights().iter().all(|&w| w == 0.0), "{:?}", u.weights());
    assert!(u.means().iter().chain(u.covs()).all(|v| v.is_finite()));
    assert!(sampled(&u, &points(), 1).iter().all(|&v| v == 0.0));
    assert_eq!(ops::inner_product(&cmf(), &u).unwrap(), vec![0.0; 3]);
    let v = op.apply_transpose(&g).unwrap();
    assert!(v.weights().iter().all(|&w| w == 0.0));
    // Composing with a far-away operator: zero-weight lobes, all finite and SPD (validated).
    let mut far_off = Mixture::new_kernel(2, 1, 1).unwrap();
    far_off.push(&[1.0], &[830.0, 800.0], &[4.0, 0.0, 0.0, 4.0]).unwrap();
    let mut far_r = Mixture::new(1, 1).unwrap();
    far_r.push(&[1.0], &[830.0], &[1e-6]).unwrap();
    let c = op.compose(&HybridOperator::new(far_off, far_r).unwrap()).unwrap();
    assert!(c.diag().weights().iter().all(|&w| w == 0.0));
    assert!(c.off().weights().iter().chain(c.off().means()).all(|v| v.is_finite()));
}

// ---------------------------------------------------------------------------------------------
// Files

fn temp_dir(tag: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("gilo-core-hybrid-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn bits(m: &Mixture) -> Vec<u64> {
    m.weights().iter().chain(m.means()).chain(m.covs()).map(|v| v.to_bits()).collect()
}

fn assert_bit_exact(a: &HybridOperator, b: &HybridOperator, what: &str) {
    assert_eq!(a, b, "{what}");
    assert_eq!(bits(a.off()), bits(b.off()), "{what}: off bits");
    assert_eq!(bits(a.diag()), bits(b.diag()), "{what}: diag bits");
    assert_eq!((&a.off().meta, &a.diag().meta, &a.meta), (&b.off().meta, &b.diag().meta, &b.meta), "{what}: meta");
}

fn file_cases() -> Vec<HybridOperator> {
    let mut rng = Rng::new(19);
    let mut off = off_kernel(&mut rng, 5, 1);
    off.weights_mut()[0] = 1.0 / 3.0;
    off.weights_mut()[1] = -1e-300;
    off.weights_mut()[2] = -0.0;
    off.meta.insert("fit".into(), serde_json::json!({"rel_l2": 0.012}));
    let mut d = diag(&mut rng, 3, 3);
    d.weights_mut()[1] = f64::MIN_POSITIVE / 8.0; // subnormal
    let mut op = HybridOperator::new(off, d).unwrap();
    op.meta.insert("material".into(), "fluorescent paper".into());
    op.meta.insert("provenance".into(), ops::provenance("test", &["a.json"]));
    vec![
        op.clone(),
        HybridOperator::empty(2).unwrap(),
        HybridOperator::identity_like(diag(&mut rng, 2, 1)).unwrap(),
        HybridOperator::new(op.off().clone(), Mixture::new(1, 1).unwrap()).unwrap(),
    ]
}

#[test]
fn files_round_trip_bit_exact_including_empty_parts() {
    let dir = temp_dir("rt");
    for (k, op) in file_cases().iter().enumerate() {
        for ext in ["json", "safetensors"] {
            let path = dir.join(format!("op{k}.{ext}"));
            write_hybrid(&path, op).unwrap();
            assert_bit_exact(&read_hybrid(&path).unwrap(), op, &format!("case {k} .{ext}"));
        }
    }
    // The safetensors crate reads our files; empty parts are zero-row tensors.
    let bytes = std::fs::read(dir.join("op1.safetensors")).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    assert_eq!(st.tensor("off.cov").unwrap().shape(), &[0, 2, 2]);
    assert_eq!(st.tensor("diag.weight").unwrap().shape(), &[0, 2]);
    let (_, header) = safetensors::SafeTensors::read_metadata(&bytes).unwrap();
    assert_eq!(header.metadata().as_ref().unwrap()["format"], HYBRID_TAG);
    let text = std::fs::read_to_string(dir.join("op0.json")).unwrap();
    assert!(text.starts_with(&format!("{{\"format\": \"{HYBRID_TAG}\"")));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Overwrites the first weight of the off-diagonal part of a safetensors file with NaN.
fn poison_safetensors(bytes: &mut [u8]) {
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    let at = 8 + n + header["off.weight"]["data_offsets"][0].as_u64().unwrap() as usize;
    bytes[at..at + 8].copy_from_slice(&f64::NAN.to_le_bytes());
}

#[test]
fn malformed_files_give_errors_naming_the_file() {
    let dir = temp_dir("bad");
    let op = file_cases().remove(0);
    let (good_json, good_st) = (dir.join("good.json"), dir.join("good.safetensors"));
    write_hybrid(&good_json, &op).unwrap();
    write_hybrid(&good_st, &op).unwrap();
    let json = std::fs::read_to_string(&good_json).unwrap();
    let st = std::fs::read(&good_st).unwrap();
    let mut nan_st = st.clone();
    poison_safetensors(&mut nan_st);
    let plain = op.diag().clone();
    let (plain_json, plain_st) = (dir.join("plain.json"), dir.join("plain.safetensors"));
    write_mixture(&plain_json, &plain).unwrap();
    write_mixture(&plain_st, &plain).unwrap();
    let one = |off: &str, diag: &str| {
        format!("{{\"format\": \"{HYBRID_TAG}\", \"off\": {off}, \"diag\": {diag}}}").into_bytes()
    };
    let spd_off =
        r#"{"dim": 2, "out_dim": 1, "gaussians": [{"weight": 1, "mean": [500, 450], "cov": [[1, 0], [0, 1]]}]}"#;
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        ("trunc.json", json.as_bytes()[..json.len() / 2].to_vec(), "invalid JSON"),
        ("trunc.safetensors", st[..st.len() / 2].to_vec(), "invalid safetensors"),
        (
            "tag.json",
            json.replacen(HYBRID_TAG, "gilo-hybrid-operator-0", 1).into_bytes(),
            "not a \"gilo-hybrid-operator-1\"",
        ),
        ("nan.json", json.replacen("0.3333333333333333", "NaN", 1).into_bytes(), "invalid JSON"),
        ("nan.safetensors", nan_st, "non-finite"),
        (
            "nospd.json",
            one(spd_off, r#"{"dim": 1, "gaussians": [{"weight": 1, "mean": [500], "cov": [[-1]]}]}"#),
            "diag: Cholesky",
        ),
        (
            "nospd_off.json",
            one(
                r#"{"dim": 2, "out_dim": 1, "gaussians": [{"weight": 1, "mean": [500, 450], "cov": [[1, 2], [2, 1]]}]}"#,
                r#"{"dim": 1, "gaussians": []}"#,
            ),
            "off: Cholesky",
        ),
        ("offdim.json", one(r#"{"dim": 1, "gaussians": []}"#, r#"{"dim": 1, "gaussians": []}"#), "2-d kernel"),
        (
            "nodiag.json",
            format!("{{\"format\": \"{HYBRID_TAG}\", \"off\": {spd_off}}}").into_bytes(),
            "missing \"diag\"",
        ),
        ("plain.json", std::fs::read(&plain_json).unwrap(), "missing \"format\""),
        ("plain.safetensors", std::fs::read(&plain_st).unwrap(), "not a \"gilo-hybrid-operator-1\" file"),
    ];
    for (name, bytes, needle) in cases {
        let path = dir.join(name);
        std::fs::write(&path, bytes).unwrap();
        let err = read_hybrid(&path).unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains(name) && msg.contains(needle), "{name}: {msg}");
        let GiloError::InFile { source, .. } = err else { panic!("{name}: not located: {msg}") };
        if name.starts_with("plain") || name.starts_with("tag") {
            assert!(matches!(*source, GiloError::Format(_)), "{name}: {source:?}");
        }
    }
    // A hybrid file read as a plain mixture is a format error naming the file, too.
    for (path, needle) in [(&good_json, "not a mixture"), (&good_st, "not a \"gilo-mixture\" file")] {
        let err = read_mixture(path).unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains(path.file_name().unwrap().to_str().unwrap()) && msg.contains(needle), "{msg}");
        assert!(matches!(err, GiloError::InFile { source, .. } if matches!(*source, GiloError::Format(_))));
    }
    assert!(read_hybrid(&dir.join("missing.json")).unwrap_err().to_string().contains("missing.json"));
    assert!(write_hybrid(&dir.join("op.txt"), &op).is_err());
    std::fs::remove_dir_all(&dir).unwrap();
}
