//! The colour of light reflected k times by a material (the paper's Eq. 17 with K₁ = … = K_k):
//! closed-form with every factor a Gaussian mixture, and on a dense grid as the reference.
//!
//! Colours are normalised so that a perfect white diffuser (r = 1, no fluorescence) under the
//! same illuminant has Y = 1; its XYZ is the white point of the CIELAB conversion.

use crate::colour::{delta_e_xyz, xyz_to_linear_srgb};
use crate::dense::{DenseOperator, Grid};
use gilo_core::hybrid::HybridOperator;
use gilo_core::ops::inner_product;
use gilo_core::{GiloError, Mixture, Result};
use serde::Serialize;

/// How a k-bounce path is evaluated in closed form (the paper's §6.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Method {
    /// Forward: compose the k operators into one throughput operator, then apply it once.
    Fwd,
    /// Backward: apply the operators one after another, starting from the illuminant.
    #[default]
    Bwd,
}

impl std::str::FromStr for Method {
    type Err = GiloError;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "fwd" => Ok(Method::Fwd),
            "bwd" => Ok(Method::Bwd),
            other => Err(GiloError::InvalidArgument(format!("unknown method '{other}' (expected fwd or bwd)"))),
        }
    }
}

/// A normalised colour: XYZ (white diffuser Y = 1), its linear sRGB, and the white point.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Colour {
    /// CIE XYZ.
    pub xyz: [f64; 3],
    /// Linear sRGB of `xyz`.
    pub linear_srgb: [f64; 3],
    /// The white diffuser's XYZ under the same illuminant (Y = 1).
    pub white: [f64; 3],
}

impl Colour {
    /// Normalises raw tristimulus values by the white's raw values (so white Y = 1).
    pub fn normalised(raw: [f64; 3], white_raw: [f64; 3]) -> Result<Self> {
        let y = white_raw[1];
        if !(y.is_finite() && y > 0.0) {
            return Err(GiloError::InvalidArgument("the illuminant has no luminance (white Y = 0)".into()));
        }
        let xyz = raw.map(|v| v / y);
        if xyz.iter().any(|v| !v.is_finite()) {
            return Err(GiloError::NonFinite("the reflected colour is not finite".into()));
        }
        Ok(Self { xyz, linear_srgb: xyz_to_linear_srgb(xyz), white: white_raw.map(|v| v / y) })
    }

    /// CIEDE2000 against another colour under the same white.
    pub fn delta_e(&self, other: &Colour) -> f64 {
        delta_e_xyz(self.xyz, other.xyz, self.white)
    }
}

fn xyz_of(cmf: &Mixture, u: &Mixture) -> Result<[f64; 3]> {
    let v = inner_product(cmf, u)?;
    v.try_into().map_err(|_| GiloError::Channels(cmf.channels(), 3))
}

/// The k-bounce spectrum `K^k[g]` by `method` (k ≥ 1).
pub fn reflected_spectrum(op: &HybridOperator, g: &Mixture, bounces: usize, method: Method) -> Result<Mixture> {
    if bounces == 0 {
        return Err(GiloError::InvalidArgument("bounces must be at least 1".into()));
    }
    match method {
        Method::Bwd => (0..bounces).try_fold(g.clone(), |u, _| op.apply(&u)),
        Method::Fwd => (1..bounces).try_fold(op.clone(), |t, _| t.compose(op))?.apply(g),
    }
}

/// The closed-form colour of `K^k[g]` against a 3-channel CMF mixture.
pub fn closed_form_colour(
    op: &HybridOperator,
    illuminant: &Mixture,
    cmf: &Mixture,
    bounces: usize,
    method: Method,
) -> Result<Colour> {
    let u = reflected_spectrum(op, illuminant, bounces, method)?;
    Colour::normalised(xyz_of(cmf, &u)?, xyz_of(cmf, illuminant)?)
}

/// Tabulated CMFs and an illuminant sampled on a dense grid, for reference colours.
#[derive(Debug, Clone)]
pub struct DenseSetup {
    /// The grid.
    pub grid: Grid,
    /// x̄, ȳ, z̄ on the grid.
    pub cmf: [Vec<f64>; 3],
    /// The illuminant on the grid.
    pub illuminant: Vec<f64>,
}

impl DenseSetup {
    /// The raw XYZ of a spectrum on the grid.
    pub fn xyz(&self, u: &[f64]) -> [f64; 3] {
        [0, 1, 2].map(|c| self.grid.integrate(&self.cmf[c], u))
    }

    /// The colour of `A^k g` on the grid.
    pub fn colour(&self, op: &DenseOperator, bounces: usize) -> Result<Colour> {
        Colour::normalised(self.xyz(&op.apply_times(&self.illuminant, bounces)), self.xyz(&self.illuminant))
    }
}
