//! The colour bias of compressed materials (the paper's Fig. 24, measured): CIEDE2000 of the
//! fitted hybrid operator and of the equal-float piecewise-constant matrix against the measured
//! matrix, per illuminant and bounce count.

use crate::baseline::PiecewiseConstant;
use crate::colour::embedded_illuminant;
use crate::dense::{DenseOperator, Grid};
use crate::measured::MeasuredOperator;
use crate::reflected::{DenseSetup, Method, closed_form_colour};
use crate::spectrum_fit::{ILLUMINANT_BUDGET, fit_columns};
use crate::table::Table;
use gilo_core::hybrid::HybridOperator;
use gilo_core::{GiloError, Mixture, Result};
use serde::Serialize;

/// One row of the table.
#[derive(Debug, Clone, Serialize)]
pub struct BiasRow {
    /// Material name.
    pub material: String,
    /// Illuminant name.
    pub illuminant: String,
    /// Bounces k.
    pub bounces: usize,
    /// ΔE₀₀ of the fitted operator (sampled densely: the material's own bias).
    pub fitted: f64,
    /// ΔE₀₀ of the fully closed-form colour (fitted illuminant and CMFs too).
    pub closed_form: f64,
    /// ΔE₀₀ of the piecewise-constant matrix with at most as many floats.
    pub piecewise_constant: f64,
    /// Floats of the fitted operator.
    pub fitted_floats: usize,
    /// Floats of the piecewise-constant matrix.
    pub baseline_floats: usize,
}

/// The illuminants of the table: D65, A, FL11 (narrow lines) and LED-B3.
pub const BIAS_ILLUMINANTS: [&str; 4] = ["D65", "A", "FL11", "LED_B3"];

/// An illuminant for the table: its table (for the dense reference) and its fitted mixture.
#[derive(Debug, Clone)]
pub struct Illuminant {
    /// Name.
    pub name: String,
    /// Tabulated values (column 0).
    pub table: Table,
    /// The 1-d mixture fitted to it.
    pub mixture: Mixture,
}

impl Illuminant {
    /// An embedded CIE illuminant ([`embedded_illuminant`]) fitted with [`ILLUMINANT_BUDGET`].
    pub fn embedded(name: &str) -> Result<Self> {
        let table = embedded_illuminant(name)
            .ok_or_else(|| GiloError::InvalidArgument(format!("no embedded illuminant called {name}")))?;
        let (mixture, _) = fit_columns(&table, &[0], ILLUMINANT_BUDGET)?;
        Ok(Self { name: name.to_string(), table, mixture })
    }
}

/// The rows for one material under every illuminant and bounce count.
pub fn bias_rows(
    measured: &MeasuredOperator,
    fitted: &HybridOperator,
    cmf_table: &Table,
    cmf: &Mixture,
    illuminants: &[Illuminant],
    bounces: &[usize],
) -> Result<Vec<BiasRow>> {
    let grid = Grid::default();
    let reference = DenseOperator::from_parts(grid.clone(), |l| measured.reflectance(l), |o, i| measured.density(o, i));
    let fitted_dense = DenseOperator::from_hybrid(grid.clone(), fitted)?;
    let floats = fitted.float_count();
    let pc = PiecewiseConstant::project(measured, PiecewiseConstant::bins_for_floats(floats), &grid)?;
    let pc_dense = pc.to_dense(grid.clone());
    let cmf_dense = [0, 1, 2].map(|c| grid.sample_table(cmf_table, c));
    let mut rows = Vec::new();
    for ill in illuminants {
        let setup =
            DenseSetup { grid: grid.clone(), cmf: cmf_dense.clone(), illuminant: grid.sample_table(&ill.table, 0) };
        for &k in bounces {
            let truth = setup.colour(&reference, k)?;
            rows.push(BiasRow {
                material: measured.name.clone(),
                illuminant: ill.name.clone(),
                bounces: k,
                fitted: setup.colour(&fitted_dense, k)?.delta_e(&truth),
                closed_form: closed_form_colour(fitted, &ill.mixture, cmf, k, Method::Bwd)?.delta_e(&truth),
                piecewise_constant: setup.colour(&pc_dense, k)?.delta_e(&truth),
                fitted_floats: floats,
                baseline_floats: pc.float_count(),
            });
        }
    }
    Ok(rows)
}

/// The rows as a Markdown table.
pub fn markdown(rows: &[BiasRow]) -> String {
    let mut s = String::from(
        "| material | illuminant | k | ΔE00 fitted | ΔE00 closed form | ΔE00 piecewise-constant | floats (fit / pc) |\n|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        s.push_str(&format!(
            "| {} | {} | {} | {:.3} | {:.3} | {:.3} | {} / {} |\n",
            r.material,
            r.illuminant,
            r.bounces,
            r.fitted,
            r.closed_form,
            r.piecewise_constant,
            r.fitted_floats,
            r.baseline_floats
        ));
    }
    s
}
