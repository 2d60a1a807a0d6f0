//! Fitting a kernel to an error target on boundary values it never saw.
//!
//! A slice fit that meets its target can still miss on new boundary values: its error against
//! the reference slices averages over every bin and pixel. So the fit runs in rounds. Round 1
//! fits to the slice target `√(E² + n²)` (E the target, n the reference's Monte Carlo noise,
//! [`ReferenceVolume::noise_rel_l2`]). After each round the kernel is solved on exact harmonic
//! solutions ([`unseen_rel_l2`]). While that misses E, the next round continues from the same
//! mixture, growing lobes up to the cap, with the kernel's own share of the slice error
//! (`√(s² − n²)`) tightened by E/unseen ([`next_kernel_error`]). It stops when the kernel meets
//! E; when the next round would aim at a kernel error below n, where the fit can no longer tell
//! the kernel's error from the reference's noise (the noise floor: a slice target under `√2 n`);
//! or at the lobe or round cap. The kernel of the round with the lowest unseen error is kept.

use crate::domain::Domain;
use crate::harmonic::{self, CHECK_INSET, CHECK_SAMPLES, Harmonic};
use crate::kernel::finish_kernel;
use crate::reference::ReferenceVolume;
use crate::solve::{SolveSettings, Solver};
use gilo_core::{GiloError, Mixture, Result};
use gilo_fit::fit::{Budget, Evaluation, FitConfig, Fitter};
use gilo_raster::render::Backend;
use serde::Serialize;
use serde_json::json;

/// The smallest grid side of the unseen checks (the reference's, if larger).
pub const UNSEEN_MIN_RES: u32 = 128;

/// Each round shrinks the kernel error it aims at by E/unseen, held within these factors: at
/// least 10% tighter, so that every round asks for more, and at most halved, so that a round
/// does not jump past the lobe count that would have done.
const SHRINK: (f64, f64) = (0.5, 0.9);

/// The kernel's largest interior rel L2 on exact harmonic solutions (x² − y², Re (x+iy)³,
/// eˣ cos y: boundary values no fit sees), normalised solves with the boundary layer
/// ([`SolveSettings::exact`]) on a `res × res` grid with
/// `res = max(reference_res, UNSEEN_MIN_RES)`. The slit angle ([`Harmonic::SlitAngle`]) is left
/// out: its error at a slit's tips, where it winds through every value, does not fall with the fit.
pub fn unseen_rel_l2(kernel: &Mixture, domain: &Domain, reference_res: u32, backend: Backend) -> Result<f64> {
    let res = reference_res.max(UNSEEN_MIN_RES);
    let solver = Solver::new(kernel, domain, (res, res), &SolveSettings::exact(backend))?;
    let mut worst = 0.0f64;
    for f in Harmonic::ALL.into_iter().filter(|f| *f != Harmonic::One) {
        worst = worst.max(harmonic::check(&solver, f, CHECK_SAMPLES, CHECK_INSET)?.all.rel_l2);
    }
    Ok(worst)
}

/// A slice target for a kernel of own error `kernel_rel_l2` on a reference of noise `noise`:
/// `√(e² + n²)`, the expected error against the slices of a kernel that far from the exact one
/// (the noise is independent of the kernel's error). Round 1 takes `e = E`.
pub fn slice_target(kernel_rel_l2: f64, noise: f64) -> f64 {
    kernel_rel_l2.hypot(noise)
}

/// The kernel's own share of a slice error: `√(s² − n²)`, 0 when the fit is within the noise.
pub fn kernel_share(slice_rel_l2: f64, noise: f64) -> f64 {
    (slice_rel_l2.powi(2) - noise.powi(2)).max(0.0).sqrt()
}

/// The kernel error the next round aims at: this round's [`kernel_share`] times E/unseen, held
/// within [0.5, 0.9] (the unseen error is taken to scale with the kernel's own error; a round
/// stopped at its iteration cap short of its target is judged by what it reached).
pub fn next_kernel_error(slice_rel_l2: f64, noise: f64, unseen: f64, target: f64) -> f64 {
    kernel_share(slice_rel_l2, noise) * (target / unseen).clamp(SHRINK.0, SHRINK.1)
}

/// What the rounds aim at, beyond the slice fit's own settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UnseenTarget {
    /// E: the largest [`unseen_rel_l2`] allowed.
    pub rel_l2: f64,
    /// The most rounds (round 1 included).
    pub max_rounds: usize,
}

/// One round of the fit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Round {
    /// The slice rel L2 this round's fit aimed at.
    pub slice_target: f64,
    /// Lobes at the end of the round.
    pub lobes: usize,
    /// Iterations of the round's fit (for a resumed round 1, those before the resume too).
    pub iterations: usize,
    /// The slice rel L2 reached.
    pub slice_rel_l2: f64,
    /// Its [`kernel_share`]: the kernel's own error beyond the reference's noise.
    pub kernel_rel_l2: f64,
    /// The kernel's [`unseen_rel_l2`] at the end of the round.
    pub unseen_rel_l2: f64,
    /// Seconds of the round: its fit and its checks.
    pub seconds: f64,
}

/// Why the rounds stopped.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Stop {
    /// The kernel meets the target on unseen boundary values.
    Met,
    /// The next round would aim at a kernel error below the reference's noise: its slice
    /// target would fall below the noise floor `√2 n`, where the fit can no longer tell the
    /// kernel's error from the Monte Carlo noise of the slices.
    NoiseFloor {
        /// The kernel error the next round would need ([`next_kernel_error`]).
        kernel_error: f64,
        /// The reference's noise, [`ReferenceVolume::noise_rel_l2`].
        noise: f64,
    },
    /// The last round ended at the lobe cap.
    LobeCap(usize),
    /// The round cap was reached.
    RoundCap(usize),
}

impl Stop {
    /// Whether the target was met.
    pub fn met(&self) -> bool {
        *self == Stop::Met
    }
}

impl std::fmt::Display for Stop {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            Stop::Met => write!(f, "the kernel meets the target on unseen boundary values"),
            Stop::NoiseFloor { kernel_error, noise } => write!(
                f,
                "the reference's noise floor forbids it: the next round would need a kernel error of \
                 {kernel_error:.4}, below the reference's Monte Carlo noise of {noise:.4} (a slice error under \
                 {floor:.4}); a reference with more walks per pixel is needed",
                floor = slice_target(noise, noise)
            ),
            Stop::LobeCap(n) => write!(f, "the lobe cap of {n} is reached"),
            Stop::RoundCap(n) => write!(f, "the round cap of {n} is reached"),
        }
    }
}

/// The outcome of [`fit_to_unseen_target`].
#[derive(Debug, Clone)]
pub struct TargetFit {
    /// The kernel of the round with the lowest unseen error ([`finish_kernel`]'s metadata, and
    /// `target_fit`: the target, whether it was met, the round and why the rounds stopped).
    pub kernel: Mixture,
    /// That kernel's errors against the reference slices.
    pub eval: Evaluation,
    /// That kernel's [`unseen_rel_l2`].
    pub unseen_rel_l2: f64,
    /// Which round it is (0-based index into `rounds`).
    pub best_round: usize,
    /// Every round, in order.
    pub rounds: Vec<Round>,
    /// Why the rounds stopped.
    pub stop: Stop,
}

/// Fits in rounds until the kernel meets `target` on unseen boundary values (module docs).
///
/// `first` is round 1's fitter, not yet run (new, or resumed from a checkpoint); its budget must
/// be [`Budget::TargetRelL2`], whose `rel_l2` is round 1's slice target (normally
/// [`slice_target`]`(E, n)`) and whose `max_lobes` caps every round. Round k > 1 continues from
/// the mixture of round k − 1 with a fresh optimiser, its slice target, and seed `seed + k − 1`,
/// so the rounds are as deterministic as one fit. `run(k, fitter)` runs round k's fitter to the
/// end (with progress, checkpoints or a stop flag as the caller likes).
pub fn fit_to_unseen_target<'a>(
    first: Fitter<'a>,
    slicer: &'a dyn gilo_fit::slicer::Slicer,
    domain: &Domain,
    reference: &ReferenceVolume,
    target: &UnseenTarget,
    run: &mut dyn FnMut(usize, &mut Fitter<'a>) -> Result<()>,
) -> Result<TargetFit> {
    let e = target.rel_l2;
    if !(e.is_finite() && e > 0.0) {
        return Err(GiloError::InvalidArgument(format!(
            "the unseen error target must be positive and finite, not {e}"
        )));
    }
    if target.max_rounds == 0 {
        return Err(GiloError::InvalidArgument("the round cap must be at least 1".into()));
    }
    let base = first.state().config.clone();
    let Budget::TargetRelL2 { rel_l2: mut round_target, max_lobes } = base.budget else {
        return Err(GiloError::InvalidArgument("the fit to an unseen error target needs a rel L2 budget".into()));
    };
    let (noise, backend) = (reference.noise_rel_l2(), first.backend());
    let mut fitter = first;
    let mut rounds = Vec::new();
    let mut best: Option<(Mixture, Evaluation, f64, usize)> = None;
    let stop = loop {
        let k = rounds.len() + 1;
        let start = std::time::Instant::now();
        run(k, &mut fitter)?;
        let (kernel, eval) = finish_kernel(&fitter, domain, reference)?;
        let unseen = unseen_rel_l2(&kernel, domain, reference.width, backend)?;
        let round = Round {
            slice_target: round_target,
            lobes: kernel.len(),
            iterations: fitter.state().iteration,
            slice_rel_l2: eval.rel_l2,
            kernel_rel_l2: kernel_share(eval.rel_l2, noise),
            unseen_rel_l2: unseen,
            seconds: start.elapsed().as_secs_f64(),
        };
        tracing::info!(
            round = k,
            slice_target = round_target,
            lobes = round.lobes,
            slice_rel_l2 = round.slice_rel_l2,
            unseen_rel_l2 = unseen,
            "fit round done"
        );
        rounds.push(round);
        if best.as_ref().is_none_or(|b| unseen < b.2) {
            best = Some((kernel, eval, unseen, k - 1));
        }
        let next = next_kernel_error(eval.rel_l2, noise, unseen, e);
        if unseen <= e {
            break Stop::Met;
        } else if next < noise {
            break Stop::NoiseFloor { kernel_error: next, noise };
        } else if round.lobes >= max_lobes {
            break Stop::LobeCap(max_lobes);
        } else if k >= target.max_rounds {
            break Stop::RoundCap(target.max_rounds);
        }
        round_target = slice_target(next, noise);
        let config = FitConfig {
            budget: Budget::TargetRelL2 { rel_l2: round_target, max_lobes },
            seed: base.seed.wrapping_add(k as u64),
            ..base.clone()
        };
        fitter = Fitter::from_mixture(slicer, config, &fitter.mixture()?, backend)?;
    };
    let (mut kernel, eval, unseen_rel_l2, best_round) =
        best.ok_or_else(|| GiloError::InvalidArgument("no round ran".into()))?;
    kernel.meta.insert(
        "target_fit".into(),
        json!({"target_rel_l2": e, "target_met": stop.met(), "unseen_rel_l2": unseen_rel_l2, "round": best_round + 1,
               "rounds": rounds.len(), "stopped_because": stop.to_string(), "reference_noise_rel_l2": noise}),
    );
    Ok(TargetFit { kernel, eval, unseen_rel_l2, best_round, rounds, stop })
}
