//! The logged history of a fit, which its report plots (the report itself is written with
//! `gilo-report`).

use serde::{Deserialize, Serialize};

/// One logged point of a fit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HistoryPoint {
    /// Iteration.
    pub iteration: usize,
    /// Training loss of that iteration's slice.
    pub loss: f64,
    /// PSNR (dB) over all slices, of the tone-mapped values, when evaluated.
    pub psnr: Option<f64>,
    /// Relative L2 of the linear values over all slices, when evaluated.
    pub rel_l2: Option<f64>,
    /// Lobes at that iteration.
    pub lobes: usize,
}
