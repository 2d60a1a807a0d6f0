//! gilo-spectral: fluorescent materials and spectra as Gaussian mixtures (the paper's §6.1).
//!
//! - [`table`]: tabulated spectra (CSV) and linear interpolation.
//! - [`bispectral`]: measured re-radiation matrices (BFC-450, CSV, the rank-1 model).
//! - [`measured`]: the cleaned, continuous measured operator every fit and reference uses.
//! - [`spectrum_fit`], [`material_fit`]: 1-d spectra and hybrid operators `K_off + r·δ` (Eq. 19).
//! - [`reflected`]: closed-form colours of k bounces (FWD and BWD), and their dense references.
//! - [`colour`], [`dense`], [`baseline`], [`bias`]: CIELAB/CIEDE2000, dense grids, the
//!   piecewise-constant baseline, and the Fig. 24 bias table.
//! - [`render`]: the spectral path tracer and its estimators (HWSS, BWD, FWD, stochastic
//!   summation, the dense reference).

pub mod baseline;
pub mod bias;
pub mod bispectral;
pub mod colour;
pub mod dense;
pub mod material_fit;
pub mod measured;
pub mod reflected;
pub mod render;
pub mod spectrum_fit;
pub mod table;

/// The embedded measured fluorescent material: the HERPIORA BFC-450 matrix (see `data/README.md`).
pub const HERPIORA_BFC: &str = include_str!("../data/HERPIORA.BFC");
