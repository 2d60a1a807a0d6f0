//! Library use of gilo-spectral: fit a measured fluorescent material (the embedded HERPIORA
//! BFC-450 matrix) as a hybrid operator, then compute the closed-form colour of light reflected
//! 1–3 times under D65, FWD and BWD, against the dense product of the measured matrix.
//!
//! `cargo run --release -p gilo-spectral --example fluorescent_colour`

use gilo_core::Result;
use gilo_spectral::bispectral::parse_bfc;
use gilo_spectral::colour::{cmf_table, embedded_illuminant};
use gilo_spectral::dense::{DenseOperator, Grid};
use gilo_spectral::material_fit::{MaterialFitOptions, fit_material};
use gilo_spectral::measured::MeasuredOperator;
use gilo_spectral::reflected::{DenseSetup, Method, closed_form_colour};
use gilo_spectral::spectrum_fit::{DEFAULT_CMF_LOBES, ILLUMINANT_BUDGET, fit_cmf, fit_columns};

fn main() -> Result<()> {
    let material = parse_bfc("HERPIORA".into(), gilo_spectral::HERPIORA_BFC)?;
    let measured = MeasuredOperator::new(&material);
    let fit = fit_material(&measured, &MaterialFitOptions::default())?;
    println!(
        "HERPIORA: {} floats ({} off-diagonal + {} diagonal lobes), off-diagonal rel L2 {:.3}",
        fit.operator.float_count(),
        fit.operator.off().len(),
        fit.operator.diag().len(),
        fit.off_rel_l2
    );
    let cmf_table = cmf_table();
    let (cmf, _) = fit_cmf(&cmf_table, DEFAULT_CMF_LOBES)?;
    let d65_table = embedded_illuminant("D65").expect("embedded");
    let (d65, _) = fit_columns(&d65_table, &[0], ILLUMINANT_BUDGET)?;
    let grid = Grid::default();
    let reference = DenseOperator::from_parts(grid.clone(), |l| measured.reflectance(l), |o, i| measured.density(o, i));
    let setup = DenseSetup {
        grid: grid.clone(),
        cmf: [0, 1, 2].map(|c| grid.sample_table(&cmf_table, c)),
        illuminant: grid.sample_table(&d65_table, 0),
    };
    for k in 1..=3 {
        let truth = setup.colour(&reference, k)?;
        let fwd = closed_form_colour(&fit.operator, &d65, &cmf, k, Method::Fwd)?;
        let bwd = closed_form_colour(&fit.operator, &d65, &cmf, k, Method::Bwd)?;
        println!(
            "k = {k}: XYZ {:.4?} (measured {:.4?}), ΔE00 {:.3}, |FWD − BWD| {:.1e}",
            bwd.xyz,
            truth.xyz,
            bwd.delta_e(&truth),
            (0..3).map(|c| (fwd.xyz[c] - bwd.xyz[c]).abs()).fold(0.0, f64::max)
        );
    }
    Ok(())
}
