//! Curve fitting tests: the hand-written Jacobian against central differences, recovery of known
//! mixtures, narrow emission lines, determinism, non-negativity, degenerate and bad input, and
//! the real CIE tables in `shared/data/spectra` (skipped with a message when absent).

use gilo_fit::curve::{
    Curve, CurveBudget, CurveFit, CurveFitOptions, CurveParameterisation, CurveSample, curve_residual_jacobian,
    fit_curve,
};
use std::path::PathBuf;
use std::time::Instant;

/// Flat parameters of lobes `(w, μ, σ)`.
fn encode(param: &CurveParameterisation, lobes: &[(f64, f64, f64)]) -> Vec<f64> {
    lobes.iter().flat_map(|&(w, mu, sigma)| param.encode(w, mu, sigma).unwrap()).collect()
}

/// The exact samples `f̂_i` of the mixture `lobes` at `x` (Point or BinAverage): the residual
/// against zero data divided by `√t_i`.
fn samples_of(x: &[f64], sample: CurveSample, lobes: &[(f64, f64, f64)]) -> Vec<f64> {
    let zero = Curve::new(x.to_vec(), vec![0.0; x.len()]).unwrap();
    let param = CurveParameterisation { non_negative: false, min_sigma: 0.0 };
    let (r, _) = curve_residual_jacobian(&zero, sample, &param, &encode(&param, lobes)).unwrap();
    let n = x.len();
    (0..n)
        .map(|i| {
            let t = 0.5 * (x[(i + 1).min(n - 1)] - x[i.saturating_sub(1)]);
            r[i] / t.sqrt()
        })
        .collect()
}

fn grid(x0: f64, x1: f64, step: f64) -> Vec<f64> {
    let n = ((x1 - x0) / step).round() as usize;
    (0..=n).map(|i| x0 + step * i as f64).collect()
}

fn bits(fit: &CurveFit) -> Vec<u64> {
    let m = &fit.mixture;
    m.weights()
        .iter()
        .chain(m.means())
        .chain(m.covs())
        .chain([&fit.rel_l2, &fit.max_abs_error])
        .map(|v| v.to_bits())
        .collect()
}

#[test]
fn jacobian_matches_central_differences() {
    // Uneven spacing so that the bins differ in width; a lobe near σ_min, one wide, one off-grid.
    let x: Vec<f64> = (0..60).map(|i| i as f64 + 0.3 * (i as f64 * 0.7).sin()).collect();
    let y: Vec<f64> = x.iter().map(|v| (-(v - 25.0f64).powi(2) / 50.0).exp() + 0.1).collect();
    let curve = Curve::new(x, y).unwrap();
    for sample in [CurveSample::Point, CurveSample::BinAverage] {
        for non_negative in [true, false] {
            let param = CurveParameterisation { non_negative, min_sigma: 0.4 };
            let w2 = if non_negative { 0.7 } else { -0.7 };
            let p = encode(&param, &[(3.0, 20.3, 4.0), (w2, 31.7, 0.45), (12.0, 40.0, 15.0), (0.8, 58.5, 1.2)]);
            let (r, jac) = curve_residual_jacobian(&curve, sample, &param, &p).unwrap();
            let n = r.len();
            assert_eq!(jac.len(), n * p.len());
            for j in 0..p.len() {
                let h = 1e-6 * p[j].abs().max(1.0);
                let mut pp = p.clone();
                pp[j] += h;
                let (rp, _) = curve_residual_jacobian(&curve, sample, &param, &pp).unwrap();
                pp[j] -= 2.0 * h;
                let (rm, _) = curve_residual_jacobian(&curve, sample, &param, &pp).unwrap();
                let column = &jac[j * n..(j + 1) * n];
                let scale = column.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                assert!(scale > 0.0, "{sample:?} non_negative={non_negative}: parameter {j} has a zero column");
                for i in 0..n {
                    let fd = (rp[i] - rm[i]) / (2.0 * h);
                    let err = (fd - column[i]).abs();
                    assert!(
                        err <= 1e-6 * scale,
                        "{sample:?} non_negative={non_negative} ∂r_{i}/∂p_{j}: analytic {} vs fd {fd} (column max {scale})",
                        column[i]
                    );
                }
            }
        }
    }
}

#[test]
fn recovers_a_known_three_lobe_mixture() {
    let lobes = [(3.0, 30.0, 5.0), (1.5, 55.0, 8.0), (2.0, 70.0, 3.0)];
    let x = grid(0.0, 100.0, 0.5);
    for sample in [CurveSample::Point, CurveSample::BinAverage] {
        let curve = Curve::new(x.clone(), samples_of(&x, sample, &lobes)).unwrap();
        let options = CurveFitOptions { budget: CurveBudget::Lobes(3), sample, ..Default::default() };
        let fit = fit_curve(&curve, &options).unwrap();
        println!("{sample:?}: rel L2 {:.3e} in {} iterations", fit.rel_l2, fit.iterations);
        assert!(fit.rel_l2 < 1e-6, "{sample:?}: rel L2 {}", fit.rel_l2);
        let mut got: Vec<(f64, f64, f64)> =
            fit.mixture.lobes().map(|l| (l.weight[0], l.mean[0], l.cov[0].sqrt())).collect();
        got.sort_by(|a, b| a.1.total_cmp(&b.1));
        for (g, want) in got.iter().zip(&lobes) {
            assert!(
                (g.0 - want.0).abs() < 1e-5 && (g.1 - want.1).abs() < 1e-5 && (g.2 - want.2).abs() < 1e-5,
                "{g:?} vs {want:?}"
            );
        }
    }
}

#[test]
fn narrow_lines_on_a_broad_base_reach_two_percent() {
    // A broad base plus five σ = 1.5 nm lines, bin-averaged over 5 nm bins (an FL-type lamp).
    let mut lobes = vec![(8000.0, 560.0, 90.0)];
    for (mu, w) in [(436.0, 120.0), (488.3, 60.0), (546.1, 300.0), (587.2, 90.0), (611.6, 250.0)] {
        lobes.push((w, mu, 1.5));
    }
    let x = grid(380.0, 780.0, 5.0);
    let curve = Curve::new(x.clone(), samples_of(&x, CurveSample::BinAverage, &lobes)).unwrap();
    let options = CurveFitOptions {
        budget: CurveBudget::TargetRelL2 { rel_l2: 0.02, max_lobes: 20 },
        sample: CurveSample::BinAverage,
        ..Default::default()
    };
    let fit = fit_curve(&curve, &options).unwrap();
    println!("narrow lines: rel L2 {:.4} with {} lobes", fit.rel_l2, fit.mixture.len());
    assert!(fit.rel_l2 <= 0.02 && fit.mixture.len() <= 20, "rel L2 {} with {} lobes", fit.rel_l2, fit.mixture.len());
}

#[test]
fn fits_are_deterministic_and_non_negative() {
    // A bump with a dip that a signed fit would carve out with a negative lobe.
    let x = grid(0.0, 100.0, 1.0);
    let y: Vec<f64> = x
        .iter()
        .map(|v| (-(v - 50.0f64).powi(2) / 400.0).exp() - 0.6 * (-(v - 50.0f64).powi(2) / 8.0).exp() + 0.02)
        .collect();
    let curve = Curve::new(x, y).unwrap();
    for sample in [CurveSample::Point, CurveSample::BinAverage] {
        let options = CurveFitOptions { budget: CurveBudget::Lobes(6), sample, ..Default::default() };
        let a = fit_curve(&curve, &options).unwrap();
        let b = fit_curve(&curve, &options).unwrap();
        assert_eq!(bits(&a), bits(&b), "{sample:?}: two runs differ");
        assert!(a.mixture.weights().iter().all(|&w| w >= 0.0), "{sample:?}: {:?}", a.mixture.weights());
        let signed = fit_curve(&curve, &CurveFitOptions { non_negative: false, ..options }).unwrap();
        println!("{sample:?}: non-negative rel L2 {:.3e}, signed {:.3e}", a.rel_l2, signed.rel_l2);
        assert!(signed.rel_l2 < a.rel_l2);
        assert!(signed.mixture.weights().iter().any(|&w| w < 0.0));
    }
}

#[test]
fn zero_and_negative_curves() {
    let x = grid(0.0, 10.0, 1.0);
    let zero = Curve::new(x.clone(), vec![0.0; x.len()]).unwrap();
    for non_negative in [true, false] {
        let fit = fit_curve(&zero, &CurveFitOptions { non_negative, ..Default::default() }).unwrap();
        assert!(fit.mixture.is_empty());
        assert_eq!((fit.rel_l2, fit.max_abs_error), (0.0, 0.0));
        assert_eq!((fit.mixture.dim(), fit.mixture.channels()), (1, 1));
    }
    // Non-negative weights cannot fit negative data: the best such fit is empty.
    let negative = Curve::new(x.clone(), x.iter().map(|v| -1.0 - v).collect()).unwrap();
    let fit = fit_curve(&negative, &CurveFitOptions::default()).unwrap();
    assert!(fit.mixture.is_empty());
    assert_eq!(fit.rel_l2, 1.0);
    // A zero budget is honoured.
    let bump = Curve::new(x.clone(), x.iter().map(|v| (-(v - 5.0f64).powi(2)).exp()).collect()).unwrap();
    let fit = fit_curve(&bump, &CurveFitOptions { budget: CurveBudget::Lobes(0), ..Default::default() }).unwrap();
    assert!(fit.mixture.is_empty());
    assert_eq!(fit.rel_l2, 1.0);
}

#[test]
fn bad_input_is_a_clean_error() {
    let err = |r: gilo_core::Result<Curve>| r.unwrap_err().to_string();
    println!("{}", err(Curve::new(vec![0.0, 1.0, 1.0], vec![1.0; 3])));
    assert!(err(Curve::new(vec![0.0, 1.0, 1.0], vec![1.0; 3])).contains("strictly increasing"));
    assert!(err(Curve::new(vec![0.0, 2.0, 1.0], vec![1.0; 3])).contains("strictly increasing"));
    assert!(err(Curve::new(vec![0.0, 1.0, 2.0], vec![1.0, f64::NAN, 1.0])).contains("non-finite"));
    assert!(err(Curve::new(vec![0.0, f64::INFINITY], vec![1.0, 1.0])).contains("non-finite"));
    assert!(err(Curve::new(vec![0.0], vec![1.0])).contains("at least 2"));
    assert!(err(Curve::new(vec![0.0, 1.0], vec![1.0])).contains("y values"));
    // The fields are public, so fit_curve checks again.
    let bad = Curve { x: vec![0.0, 1.0], y: vec![f64::NAN, 1.0] };
    assert!(fit_curve(&bad, &CurveFitOptions::default()).is_err());
    let good = Curve::new(vec![0.0, 1.0, 2.0], vec![0.0, 1.0, 0.0]).unwrap();
    assert!(fit_curve(&good, &CurveFitOptions { min_sigma: f64::NAN, ..Default::default() }).is_err());
    let target = CurveBudget::TargetRelL2 { rel_l2: -1.0, max_lobes: 3 };
    assert!(fit_curve(&good, &CurveFitOptions { budget: target, ..Default::default() }).is_err());
    let param = CurveParameterisation { non_negative: true, min_sigma: 0.5 };
    assert!(param.encode(-1.0, 0.0, 1.0).is_err());
    assert!(param.encode(1.0, 0.0, 0.5).is_err());
    assert!(curve_residual_jacobian(&good, CurveSample::Point, &param, &[0.0, 1.0]).is_err());
    // A two-sample curve is enough.
    let two = Curve::new(vec![0.0, 1.0], vec![1.0, 2.0]).unwrap();
    assert!(fit_curve(&two, &CurveFitOptions::default()).unwrap().rel_l2 < 1.0);
}

// --- Real data ---------------------------------------------------------------------------------

fn spectra_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/spectra")
}

/// The numeric columns of a CSV with `#` comments and one header line, or `None` (with a message)
/// when the file is absent.
fn read_columns(name: &str) -> Option<Vec<Vec<f64>>> {
    let path = spectra_dir().join(name);
    let Ok(text) = std::fs::read_to_string(&path) else {
        println!("skipping: {} is absent", path.display());
        return None;
    };
    let mut columns: Vec<Vec<f64>> = Vec::new();
    for line in text.lines().filter(|l| !l.starts_with('#') && !l.trim().is_empty()).skip(1) {
        let values: Vec<f64> = line.split(',').map(|v| v.trim().parse().unwrap()).collect();
        columns.resize(values.len(), Vec::new());
        for (c, v) in columns.iter_mut().zip(values) {
            c.push(v);
        }
    }
    Some(columns)
}

fn fit_lobes(curve: &Curve, lobes: usize, sample: CurveSample) -> (CurveFit, f64) {
    let start = Instant::now();
    let options = CurveFitOptions { budget: CurveBudget::Lobes(lobes), sample, ..Default::default() };
    let fit = fit_curve(curve, &options).unwrap();
    (fit, start.elapsed().as_secs_f64())
}

#[test]
fn cie_1931_colour_matching_functions() {
    let Some(cols) = read_columns("cie1931_2deg_cmf.csv") else { return };
    let names = ["x̄", "ȳ", "z̄"];
    println!("CMF rel L2 (Point, 1 nm), lobes 1..=8:");
    let mut y3 = f64::NAN;
    for (c, name) in names.iter().enumerate() {
        let curve = Curve::new(cols[0].clone(), cols[c + 1].clone()).unwrap();
        let mut row = format!("{name}:");
        let mut total = 0.0;
        for lobes in 1..=8 {
            let (fit, secs) = fit_lobes(&curve, lobes, CurveSample::Point);
            assert!(fit.mixture.weights().iter().all(|&w| w >= 0.0));
            row += &format!(" {:.4}", fit.rel_l2);
            total += secs;
            if c == 1 && lobes == 3 {
                y3 = fit.rel_l2;
            }
        }
        println!("{row}   ({total:.3} s for all eight)");
    }
    // Measured 0.0095 (1 lobe 0.050, 2 lobes 0.014).
    assert!(y3 < 0.011, "ȳ with 3 lobes: rel L2 {y3}");
}

#[test]
fn cie_illuminants() {
    println!("Illuminant rel L2 (BinAverage, 5 nm) at 4/8/16/24 lobes:");
    let (mut fl11_20, mut fl11_20_narrow) = (f64::NAN, f64::NAN);
    for name in ["D65", "A", "FL11", "LED_B3"] {
        let Some(cols) = read_columns(&format!("illuminant_{name}.csv")) else { return };
        let curve = Curve::new(cols[0].clone(), cols[1].clone()).unwrap();
        let mut row = format!("{name}:");
        for lobes in [4, 8, 16, 24] {
            let (fit, secs) = fit_lobes(&curve, lobes, CurveSample::BinAverage);
            assert!(fit.mixture.weights().iter().all(|&w| w >= 0.0));
            row += &format!(" {:.4} ({} lobes, {:.0} ms)", fit.rel_l2, fit.mixture.len(), 1e3 * secs);
        }
        println!("{row}");
        if name == "FL11" {
            fl11_20 = fit_lobes(&curve, 20, CurveSample::BinAverage).0.rel_l2;
            // The automatic σ_min (half the 5 nm spacing) is what limits FL11: its lines are
            // narrower. A 1 nm floor reaches well under 1%.
            let options = CurveFitOptions {
                budget: CurveBudget::Lobes(20),
                sample: CurveSample::BinAverage,
                min_sigma: 1.0,
                ..Default::default()
            };
            fl11_20_narrow = fit_curve(&curve, &options).unwrap().rel_l2;
            println!(
                "FL11 with 20 lobes: rel L2 {fl11_20:.4} (σ_min auto = 2.5 nm), {fl11_20_narrow:.4} (σ_min = 1 nm)"
            );
        }
    }
    // Measured 0.0258 and 0.0041.
    assert!(fl11_20 < 0.03, "FL11 with 20 lobes: rel L2 {fl11_20}");
    assert!(fl11_20_narrow < 0.006, "FL11 with 20 lobes, σ_min = 1 nm: rel L2 {fl11_20_narrow}");
}

#[test]
fn thirty_lobes_on_five_hundred_samples_is_fast() {
    let Some(cols) = read_columns("cie1931_2deg_cmf.csv") else { return };
    let curve = Curve::new(cols[0].clone(), cols[2].clone()).unwrap();
    let (fit, secs) = fit_lobes(&curve, 30, CurveSample::Point);
    println!(
        "ȳ, 30 lobes on {} samples: rel L2 {:.2e}, {} iterations, {secs:.3} s",
        curve.x.len(),
        fit.rel_l2,
        fit.iterations
    );
    assert_eq!(fit.mixture.len(), 30);
    assert!(fit.rel_l2 < 1e-4, "rel L2 {}", fit.rel_l2);
    // About 0.4 s on a shared 2-core machine; the bound only catches gross regressions, since
    // other jobs may share the CPU (and debug builds are far slower).
    if !cfg!(debug_assertions) {
        assert!(secs < 5.0, "{secs} s");
    }
}

#[test]
fn bin_averages_match_quadrature_far_into_the_tails() {
    // Bins up to ~25σ from the lobe: the erfc-based averages keep their relative precision.
    let x = grid(-30.0, 30.0, 0.75);
    let (w, mu, sigma) = (2.5, 0.3, 1.1);
    let got = samples_of(&x, CurveSample::BinAverage, &[(w, mu, sigma)]);
    let pdf = |v: f64| w * (-0.5 * ((v - mu) / sigma).powi(2)).exp() / (sigma * (2.0 * std::f64::consts::PI).sqrt());
    let n = x.len();
    for i in 0..n {
        let a = if i == 0 { x[0] - 0.375 } else { 0.5 * (x[i - 1] + x[i]) };
        let b = if i == n - 1 { x[n - 1] + 0.375 } else { 0.5 * (x[i] + x[i + 1]) };
        // Composite Simpson, 20000 panels (relative error ~1e-14 even 28σ out).
        let m = 20000;
        let h = (b - a) / m as f64;
        let sum: f64 = (0..=m)
            .map(|k| {
                pdf(a + k as f64 * h)
                    * if k == 0 || k == m {
                        1.0
                    } else if k % 2 == 1 {
                        4.0
                    } else {
                        2.0
                    }
            })
            .sum();
        let want = sum * h / 3.0 / (b - a);
        if want < 1e-290 {
            continue;
        }
        assert!((got[i] - want).abs() <= 1e-11 * want, "bin {i} at {}: {} vs quadrature {want}", x[i], got[i]);
    }
}
