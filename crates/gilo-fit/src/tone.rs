//! The value the loss compares. HDR references (a sun thousands of times brighter than the sky)
//! would let one pixel swallow the fit, so the loss can compare `t(x) = sign(x) ln(1 + |x|)`
//! instead of `x`: monotone, odd, defined for the negative values a mixture with negative lobes
//! can produce, with `t'(x) = 1/(1 + |x|)`. The mixture itself stays linear.

use serde::{Deserialize, Serialize};

/// The tone curve applied before the loss.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Tone {
    /// Compare linear values.
    Linear,
    /// Compare `sign(x) ln(1 + |x|)`.
    Log1p,
}

impl Tone {
    /// `t(x)`.
    pub fn apply(self, x: f32) -> f32 {
        match self {
            Tone::Linear => x,
            Tone::Log1p => x.signum() * x.abs().ln_1p(),
        }
    }

    /// `t'(x)`.
    pub fn derivative(self, x: f32) -> f32 {
        match self {
            Tone::Linear => 1.0,
            Tone::Log1p => 1.0 / (1.0 + x.abs()),
        }
    }

    /// Applies `t` to every value.
    pub fn map(self, data: &[f32]) -> Vec<f32> {
        data.iter().map(|&x| self.apply(x)).collect()
    }
}
