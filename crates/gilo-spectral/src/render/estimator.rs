//! The estimators of a path's spectral integral (the paper's Eq. 17),
//! `XYZ = ∫ [x̄, ȳ, z̄](λ) (K₁ K₂ ⋯ K_k g)(λ) dλ`, behind one interface.
//!
//! Every material is diffuse, `f = K / π`, and directions are sampled without regard to
//! wavelength, so a path's geometry gives a wavelength-free weight and its spectral part is the
//! operator chain alone: the integrator ([`super::integrator`]) calls [`PathSpectrum::push`] at
//! each vertex and [`PathSpectrum::connect`] at each light connection, and scales the result by
//! the geometric weight. The estimators draw from their own generator, so one seed traces the
//! same geometric paths under every estimator.

use super::closed_form::{Bwd, FwdCompose, FwdTranspose};
use super::hwss::Hwss;
use super::material::{Emission, Material, Observer};
use super::reference::Dense;
use gilo_core::synthetic::Rng;
use gilo_core::{GiloError, Result};

/// Lobes kept after each operator by the stochastic-summation estimators (the paper's N = 4).
pub const MC_LOBES: usize = 4;

/// The most lobes an exact closed form may hold (about 100 MB of 1-d lobes).
pub const MAX_EXACT_LOBES: usize = 1 << 22;

/// The spectral part of one path.
pub trait PathSpectrum<'a> {
    /// Starts a camera path.
    fn begin(&mut self, rng: &mut Rng);
    /// Appends the operator of the material at the next vertex; `false` when no light can
    /// pass any more (the path may stop).
    fn push(&mut self, material: &'a Material, rng: &mut Rng) -> Result<bool>;
    /// The XYZ of the chain so far applied to the emission `g`.
    fn connect(&mut self, emission: &Emission, rng: &mut Rng) -> Result<[f64; 3]>;
}

/// Which estimator renders.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Estimator {
    /// Hero-wavelength spectral sampling with fluorescence (the baseline).
    Hwss,
    /// Backward: operators applied from the light, in closed form.
    Bwd,
    /// Forward by composing the 2-d operators into the throughput (the paper's FWD; faster
    /// than fwd-transpose on the shipped scenes).
    Fwd,
    /// Forward: the importance of x̄, ȳ and z̄ pushed through each operator's transpose.
    FwdTranspose,
    /// fwd-transpose with stochastic summation: 4 lobes per colour channel after each operator.
    FwdMc,
    /// Backward with stochastic summation: 4 lobes after each operator.
    BwdMc,
    /// Dense spectra on a 5 nm grid: no wavelength noise.
    Reference,
}

impl Estimator {
    /// Every estimator in report order.
    pub const ALL: [Estimator; 7] = [
        Estimator::Hwss,
        Estimator::Bwd,
        Estimator::Fwd,
        Estimator::FwdTranspose,
        Estimator::FwdMc,
        Estimator::BwdMc,
        Estimator::Reference,
    ];

    /// The command-line name.
    pub fn name(self) -> &'static str {
        match self {
            Estimator::Hwss => "hwss",
            Estimator::Bwd => "bwd",
            Estimator::Fwd => "fwd",
            Estimator::FwdTranspose => "fwd-transpose",
            Estimator::FwdMc => "fwd-mc",
            Estimator::BwdMc => "bwd-mc",
            Estimator::Reference => "reference",
        }
    }

    /// True for the estimators whose cost grows exponentially with depth.
    pub fn exact_closed_form(self) -> bool {
        matches!(self, Estimator::Bwd | Estimator::Fwd | Estimator::FwdTranspose)
    }

    /// A fresh per-thread state over `observer`.
    pub fn state<'a>(self, observer: &'a Observer) -> Box<dyn PathSpectrum<'a> + 'a> {
        match self {
            Estimator::Hwss => Box::new(Hwss::new(observer)),
            Estimator::Bwd => Box::new(Bwd::new(observer, None)),
            Estimator::BwdMc => Box::new(Bwd::new(observer, Some(MC_LOBES))),
            Estimator::Fwd => Box::new(FwdCompose::new(observer)),
            Estimator::FwdTranspose => Box::new(FwdTranspose::new(observer, None)),
            Estimator::FwdMc => Box::new(FwdTranspose::new(observer, Some(MC_LOBES))),
            Estimator::Reference => Box::new(Dense::new(observer)),
        }
    }
}

impl std::fmt::Display for Estimator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(self.name())
    }
}

impl std::str::FromStr for Estimator {
    type Err = GiloError;
    fn from_str(s: &str) -> Result<Self> {
        Estimator::ALL.into_iter().find(|e| e.name() == s).ok_or_else(|| {
            GiloError::InvalidArgument(format!(
                "unknown estimator '{s}' (expected {})",
                Estimator::ALL.map(|e| e.name()).join(", ")
            ))
        })
    }
}

/// An error for an exact closed form that outgrew [`MAX_EXACT_LOBES`].
pub(super) fn too_many_lobes(lobes: usize) -> GiloError {
    GiloError::InvalidArgument(format!(
        "an exact closed form needs {lobes} lobes (cap {MAX_EXACT_LOBES}); use fwd-mc or bwd-mc, or a lower depth"
    ))
}
