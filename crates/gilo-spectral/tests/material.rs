//! Fitted materials against the measured matrices: the colour targets at the default budget,
//! FWD = BWD, closed forms against dense quadrature of the same mixtures, and the equal-float
//! piecewise-constant baseline.

use gilo_core::Mixture;
use gilo_core::hybrid::HybridOperator;
use gilo_fit::curve::CurveBudget;
use gilo_spectral::baseline::PiecewiseConstant;
use gilo_spectral::bias::{BIAS_ILLUMINANTS, Illuminant, bias_rows};
use gilo_spectral::bispectral::{Bispectral, parse_bfc};
use gilo_spectral::colour::{cmf_table, embedded_illuminant};
use gilo_spectral::dense::{DenseOperator, Grid};
use gilo_spectral::material_fit::{DEFAULT_MAX_FLOATS, MaterialFitOptions, fit_material};
use gilo_spectral::measured::MeasuredOperator;
use gilo_spectral::reflected::{Colour, Method, closed_form_colour, reflected_spectrum};
use gilo_spectral::spectrum_fit::{DEFAULT_CMF_LOBES, fit_cmf, fit_columns};
use std::path::PathBuf;

fn herpiora() -> Bispectral {
    parse_bfc("HERPIORA".into(), include_str!("../data/HERPIORA.BFC")).unwrap()
}

/// The shared measured materials, when the checkout sits beside `shared/`.
fn shared_materials() -> Vec<Bispectral> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/spectra/bispectral");
    let mut paths: Vec<PathBuf> = std::fs::read_dir(&dir)
        .map(|r| {
            r.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| p.extension().is_some_and(|e| e == "BFC")).collect()
        })
        .unwrap_or_default();
    paths.sort();
    if paths.is_empty() {
        eprintln!("no shared materials under {}: testing the embedded one only", dir.display());
    }
    paths.iter().map(|p| Bispectral::read(p).unwrap()).collect()
}

#[test]
fn default_fits_meet_one_jnd_at_150_floats_and_beat_piecewise_constant() {
    let mut materials = shared_materials();
    if materials.is_empty() {
        materials.push(herpiora());
    }
    let cmf_t = cmf_table();
    let (cmf, _) = fit_cmf(&cmf_t, DEFAULT_CMF_LOBES).unwrap();
    let ills: Vec<Illuminant> = BIAS_ILLUMINANTS.iter().map(|n| Illuminant::embedded(n).unwrap()).collect();
    let mut rows = Vec::new();
    for m in &materials {
        let measured = MeasuredOperator::new(m);
        let fit = fit_material(&measured, &MaterialFitOptions::default()).unwrap();
        assert!(fit.operator.float_count() <= DEFAULT_MAX_FLOATS);
        rows.extend(bias_rows(&measured, &fit.operator, &cmf_t, &cmf, &ills, &[1]).unwrap());
    }
    let mean = |f: fn(&gilo_spectral::bias::BiasRow) -> f64| rows.iter().map(f).sum::<f64>() / rows.len() as f64;
    let (fitted, closed, pc) = (mean(|r| r.fitted), mean(|r| r.closed_form), mean(|r| r.piecewise_constant));
    eprintln!(
        "k = 1 over {} cases: mean ΔE00 fitted {fitted:.3}, closed form {closed:.3}, piecewise-constant {pc:.3}",
        rows.len()
    );
    assert!(fitted <= 1.0 && closed <= 1.0, "mean ΔE00 fitted {fitted}, closed form {closed}");
    assert!(fitted < pc, "the fit ({fitted}) must beat the equal-float piecewise-constant matrix ({pc})");
}

#[test]
fn fwd_and_bwd_agree_and_match_dense_quadrature_of_the_same_mixtures() {
    let measured = MeasuredOperator::new(&herpiora());
    let options = MaterialFitOptions { iterations: 300, ..MaterialFitOptions::default() };
    let op = fit_material(&measured, &options).unwrap().operator;
    let (cmf, _) = fit_cmf(&cmf_table(), 4).unwrap();
    let d65 = fit_columns(&embedded_illuminant("D65").unwrap(), &[0], CurveBudget::Lobes(8)).unwrap().0;
    let grid = Grid::default();
    let dense_op = DenseOperator::from_hybrid(grid.clone(), &op).unwrap();
    let g = grid.sample_mixture(&d65, 0).unwrap();
    let cmf_dense: Vec<Vec<f64>> = (0..3).map(|c| grid.sample_mixture(&cmf, c).unwrap()).collect();
    let xyz = |u: &[f64]| [0, 1, 2].map(|c| grid.integrate(&cmf_dense[c], u));
    for k in 1..=3 {
        let fwd = closed_form_colour(&op, &d65, &cmf, k, Method::Fwd).unwrap();
        let bwd = closed_form_colour(&op, &d65, &cmf, k, Method::Bwd).unwrap();
        for c in 0..3 {
            assert!((fwd.xyz[c] - bwd.xyz[c]).abs() <= 1e-10 * bwd.xyz[c].abs(), "k={k}: {fwd:?} vs {bwd:?}");
        }
        let dense = Colour::normalised(xyz(&dense_op.apply_times(&g, k)), xyz(&g)).unwrap();
        for c in 0..3 {
            let rel = (dense.xyz[c] - bwd.xyz[c]).abs() / bwd.xyz[c].abs();
            assert!(rel < 1e-3, "k={k} channel {c}: closed form {} vs 1-nm quadrature {}", bwd.xyz[c], dense.xyz[c]);
        }
        // Pushing the CMFs through Kᵀ from the camera side gives the same colour.
        let raw: Vec<f64> = (0..3)
            .map(|c| {
                let mut x = Mixture::new(1, 1).unwrap();
                for l in cmf.lobes().filter(|l| l.weight[c] != 0.0) {
                    x.push(&[l.weight[c]], l.mean, l.cov).unwrap();
                }
                let importance = (0..k).try_fold(x, |w, _| op.apply_transpose(&w)).unwrap();
                gilo_core::ops::inner_product(&importance, &d65).unwrap()[0]
            })
            .collect();
        let white_y = gilo_core::ops::inner_product(&cmf, &d65).unwrap()[1];
        for (r, want) in raw.iter().zip(bwd.xyz) {
            assert!((r / white_y - want).abs() <= 1e-10 * want.abs());
        }
    }
    assert!(reflected_spectrum(&op, &d65, 0, Method::Bwd).is_err());
}

#[test]
fn a_non_fluorescent_material_fits_without_an_off_diagonal() {
    let grid: Vec<f64> = (0..=40).map(|k| 380.0 + 10.0 * k as f64).collect();
    let n = grid.len();
    let values: Vec<f64> = (0..n * n).map(|k| if k / n == k % n { 0.5 } else { 0.0 }).collect();
    let m = Bispectral::new("grey".into(), grid.clone(), grid, values).unwrap();
    let fit = fit_material(&MeasuredOperator::new(&m), &MaterialFitOptions::default()).unwrap();
    assert!(fit.operator.off().is_empty());
    let (cmf, _) = fit_cmf(&cmf_table(), DEFAULT_CMF_LOBES).unwrap();
    let d65 = fit_columns(&embedded_illuminant("D65").unwrap(), &[0], CurveBudget::Lobes(16)).unwrap().0;
    let c = closed_form_colour(&fit.operator, &d65, &cmf, 1, Method::Bwd).unwrap();
    assert!((c.xyz[1] - 0.5).abs() < 0.01, "a 50% grey reflects Y = 0.5: {:?}", c.xyz);
    let empty = HybridOperator::empty(1).unwrap();
    assert_eq!(closed_form_colour(&empty, &d65, &cmf, 1, Method::Fwd).unwrap().xyz, [0.0; 3]);
}

#[test]
fn piecewise_constant_baseline_counts_floats_and_keeps_mass() {
    assert_eq!(PiecewiseConstant::floats_for_bins(15), 135);
    assert_eq!(PiecewiseConstant::bins_for_floats(150), 15);
    let measured = MeasuredOperator::new(&herpiora());
    let grid = Grid::default();
    let pc = PiecewiseConstant::project(&measured, 15, &grid).unwrap();
    let exact = DenseOperator::from_parts(grid.clone(), |l| measured.reflectance(l), |o, i| measured.density(o, i));
    let approx = pc.to_dense(grid.clone());
    let flat = vec![1.0; grid.len()];
    let (a, b): (f64, f64) = (exact.apply(&flat).iter().sum(), approx.apply(&flat).iter().sum());
    assert!((a - b).abs() < 1e-9 * a, "the projection keeps the operator's total mass: {a} vs {b}");
}
