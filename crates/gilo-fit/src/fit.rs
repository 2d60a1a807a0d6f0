//! The fitting loop: slice the N-d mixture at a reference slice, splat it, compare it with the
//! reference, and back-propagate by hand through the loss, the rasteriser, the slice and the
//! parameterisation; then step Adam. Densify, prune and stop at a target.
//!
//! Determinism: every random choice draws from one seeded generator whose state is checkpointed
//! with the parameters and the optimiser, and the CPU rasteriser gives the same bits every run,
//! so an interrupted fit resumed from its checkpoint ends bit-identical to an uninterrupted one.

use crate::adam::{Adam, AdamConfig, ParamGroup, Schedule};
use crate::density;
use crate::history::HistoryPoint;
use crate::init::initial_mixture;
use crate::loss::{ImageShape, LossKind, Mask, loss};
use crate::merge::{RunnallsOptions, Target, reduce_runnalls};
use crate::params::{Group, MixtureGrad, Params};
use crate::slice::{SliceCache, slice_backward, slice_forward};
use crate::slicer::{Slice, Slicer};
use crate::tone::Tone;
use gilo_core::io::AtomicFile;
use gilo_core::synthetic::Rng;
use gilo_core::{GiloError, Mixture, Result};
use gilo_image::Image;
use gilo_raster::MaskImage;
use gilo_raster::render::{Backend, PatchMask, RenderOptions, render_backward, render_mixture};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::borrow::Cow;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

/// How the model size is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Budget {
    /// Exactly this many lobes (pruned lobes are replaced by splits).
    Lobes(usize),
    /// This many lobes, reached coarse to fine: start from a few wide lobes and split the
    /// `grow_fraction` with the largest gradients at every densification until the count is
    /// reached, then hold it. A function over many dimensions (PRT's 4D kernel) is tiled far
    /// better this way than by seeding every lobe at once, small.
    GrowTo(usize),
    /// Grow from a few lobes by splitting until the PSNR over all slices reaches `psnr_db`, or
    /// `max_lobes` is reached.
    TargetPsnr {
        /// Target PSNR in dB (of the tone-mapped values).
        psnr_db: f64,
        /// Lobe cap.
        max_lobes: usize,
    },
    /// Grow as for `TargetPsnr` until the relative L2 error of the linear values over all slices,
    /// `‖x̂ − x‖₂ / ‖x‖₂` (masked pixels), falls to `rel_l2`.
    TargetRelL2 {
        /// Target relative L2 error.
        rel_l2: f64,
        /// Lobe cap.
        max_lobes: usize,
    },
}

impl Budget {
    /// Whether the budget stops at an error target (and so must evaluate at every densification).
    fn is_target(&self) -> bool {
        matches!(self, Budget::TargetPsnr { .. } | Budget::TargetRelL2 { .. })
    }

    /// Whether the evaluated errors meet this budget's target (never for a fixed lobe count).
    fn reached(&self, e: &Evaluation) -> bool {
        match *self {
            Budget::Lobes(_) | Budget::GrowTo(_) => false,
            Budget::TargetPsnr { psnr_db, .. } => e.psnr_db >= psnr_db,
            Budget::TargetRelL2 { rel_l2, .. } => e.rel_l2 <= rel_l2,
        }
    }
}

/// Errors of the current mixture over all slices.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Evaluation {
    /// PSNR (dB) of the tone-mapped values, `10 log10(peak² / MSE)`, peak = largest |reference|.
    pub psnr_db: f64,
    /// Relative L2 of the linear values, `‖x̂ − x‖₂ / ‖x‖₂`.
    pub rel_l2: f64,
}

/// The data term of the fit, per slice, on tone-mapped values.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum Objective {
    /// `L1 + λ·D-SSIM`, the 3DGS photometric loss: for images, where structure matters.
    #[default]
    L1DSsim,
    /// Mean squared error. Its minimiser is the mean of the reference's noise, so the fit is
    /// unbiased on Monte Carlo references. L1's minimiser is the median, which for the sparse
    /// counts of a histogram is biased low: near a Poisson domain's boundary most z bins of a
    /// pixel are empty and a few hold all its walks.
    L2,
}

/// How each step draws its slices (a strategy, not a constant: a fit over several slice kinds,
/// such as PRT's direction and vertex slices, wants every kind in turn).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SliceChoice {
    /// Uniformly over all slices, with replacement.
    #[default]
    Uniform,
    /// Step i draws kind `i mod kinds` ([`Slicer::kind`]), uniformly within the kind: each kind
    /// gets an equal share of the steps however many slices it has.
    AlternateKinds,
}

/// Everything that determines a fit (stored in checkpoints; a resume must match it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitConfig {
    /// Model size rule.
    pub budget: Budget,
    /// Iteration cap.
    pub iterations: usize,
    /// Seed of every random choice.
    pub seed: u64,
    /// Tone curve applied before the loss.
    pub tone: Tone,
    /// The data term compared per slice.
    #[serde(default)]
    pub objective: Objective,
    /// Weight λ of D-SSIM in `L1 + λ·D-SSIM` ([`Objective::L1DSsim`]).
    pub dssim_lambda: f64,
    /// With a tone curve, weight β of the linear energy anchor `β · mean|x̂ − x| / mean|x|`: an L1
    /// term on linear values, so every pixel pulls with the same strength (a sun cannot swallow
    /// the fit) but an energy overshoot that the log curve hides still costs.
    pub linear_l1: f64,
    /// Mean learning rate, in units of the slice domain's diagonal.
    pub lr_mean: f64,
    /// Cholesky learning rate (log-diagonal and normalised off-diagonal, both unitless).
    pub lr_cholesky: f64,
    /// Weight learning rate, in θ of `w = a sinh θ` (a relative rate for |w| ≫ a; see `Params`).
    pub lr_weight: f64,
    /// Final learning-rate factor of the log-linear decay over `iterations`.
    pub lr_final_factor: f64,
    /// Densify/prune (and, for a PSNR target, evaluate) every this many iterations.
    pub densify_every: usize,
    /// Fraction of lobes split per densification when growing.
    pub grow_fraction: f64,
    /// Prune lobes whose |weight| falls below this fraction of the largest.
    pub prune_relative: f64,
    /// Merge pairs (Runnalls, over k-nearest-neighbour candidates) whose merge cost is at most
    /// this fraction of the total |mass|; 0 disables merging.
    pub merge_relative: f64,
    /// Write a checkpoint every this many iterations (0: never, except on interrupt).
    pub checkpoint_every: usize,
    /// Slices per optimisation step (drawn with replacement; their gradients are averaged). A
    /// volume of many slices wants several, so that every lobe sees a gradient often enough.
    pub batch: usize,
    /// How each step draws its slices.
    #[serde(default)]
    pub slice_choice: SliceChoice,
}

impl Default for FitConfig {
    fn default() -> Self {
        Self {
            budget: Budget::Lobes(100),
            iterations: 1500,
            seed: 1,
            tone: Tone::Linear,
            objective: Objective::L1DSsim,
            dssim_lambda: 0.2,
            linear_l1: 0.25,
            lr_mean: 2e-3,
            lr_cholesky: 1e-2,
            lr_weight: 2e-2,
            lr_final_factor: 0.05,
            densify_every: 100,
            grow_fraction: 0.5,
            prune_relative: 1e-4,
            merge_relative: 1e-4,
            checkpoint_every: 200,
            batch: 1,
            slice_choice: SliceChoice::Uniform,
        }
    }
}

impl FitConfig {
    fn check(&self) -> Result<()> {
        let bad = |m: &str| Err(GiloError::InvalidArgument(m.into()));
        match self.budget {
            Budget::Lobes(0) | Budget::GrowTo(0) => return bad("the lobe budget must be at least 1"),
            Budget::TargetPsnr { psnr_db, max_lobes } if !(psnr_db.is_finite() && max_lobes > 0) => {
                return bad("the PSNR target must be finite and the lobe cap ≥ 1");
            }
            Budget::TargetRelL2 { rel_l2, max_lobes } if !(rel_l2.is_finite() && rel_l2 > 0.0 && max_lobes > 0) => {
                return bad("the relative L2 target must be positive and the lobe cap ≥ 1");
            }
            _ => {}
        }
        let rates = [self.lr_mean, self.lr_cholesky, self.lr_weight, self.lr_final_factor, self.grow_fraction];
        if rates.iter().any(|r| !(r.is_finite() && *r > 0.0)) || self.densify_every == 0 || self.batch == 0 {
            return bad("learning rates, decay, grow fraction, densify interval and batch must be positive");
        }
        Ok(())
    }

    fn initial_lobes(&self) -> usize {
        match self.budget {
            Budget::Lobes(n) => n,
            Budget::GrowTo(n) | Budget::TargetPsnr { max_lobes: n, .. } | Budget::TargetRelL2 { max_lobes: n, .. } => {
                n.min(16)
            }
        }
    }

    fn max_lobes(&self) -> usize {
        match self.budget {
            Budget::Lobes(n) | Budget::GrowTo(n) => n,
            Budget::TargetPsnr { max_lobes, .. } | Budget::TargetRelL2 { max_lobes, .. } => max_lobes,
        }
    }
}

/// The complete resumable state of a fit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitState {
    /// Format tag.
    pub format: String,
    /// The configuration the state belongs to.
    pub config: FitConfig,
    /// Iterations completed.
    pub iteration: usize,
    /// Current parameters.
    pub params: Params,
    /// Optimiser state.
    pub adam: Adam,
    /// Generator state.
    pub rng: u64,
    /// Per-lobe accumulated ‖Lᵀ ∂L/∂μ‖ since the last densification (the split criterion).
    pub grad_accum: Vec<f64>,
    /// Logged history.
    pub history: Vec<HistoryPoint>,
    /// True once the target was reached (or the iterations ran out).
    pub done: bool,
}

const FORMAT: &str = "gilo-fit-checkpoint-2";

/// Why [`Fitter::run`] returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// Finished: the target or the iteration cap was reached.
    Finished,
    /// Interrupted by the stop flag; a checkpoint was written if a path was given.
    Interrupted,
}

/// What the progress callback sees after each iteration.
#[derive(Debug, Clone, Copy)]
pub struct Progress {
    /// Iterations completed.
    pub iteration: usize,
    /// Iteration cap.
    pub iterations: usize,
    /// This iteration's loss.
    pub loss: f64,
    /// Last evaluated PSNR (dB).
    pub psnr: Option<f64>,
    /// Last evaluated relative L2 of the linear values.
    pub rel_l2: Option<f64>,
    /// Current lobe count.
    pub lobes: usize,
}

/// A reference slice prepared for fitting: tone-mapped reference and the render options.
#[derive(Clone)]
struct Prepared {
    slice: Slice,
    target: Vec<f32>,
    options: RenderOptions,
    /// Mean |reference| (linear), the scale of the linear energy anchor.
    mean_abs_reference: f64,
}

/// Fits a mixture to a [`Slicer`]'s slices.
pub struct Fitter<'a> {
    /// Every slice prepared once, or none when the slicer asks for lazy slices
    /// ([`Slicer::keep_prepared`]).
    prepared: Vec<Prepared>,
    /// The slice indices of each kind ([`Slicer::kind`]).
    by_kind: Vec<Vec<usize>>,
    state: FitState,
    backend: Backend,
    slicer: &'a dyn Slicer,
}

impl<'a> Fitter<'a> {
    /// A fresh fit: seeded initialisation and a new optimiser.
    pub fn new(slicer: &'a dyn Slicer, config: FitConfig, backend: Backend) -> Result<Self> {
        config.check()?;
        let mut rng = Rng::new(config.seed);
        let m = initial_mixture(slicer, config.initial_lobes(), config.tone, &mut rng)?;
        Self::starting_from(slicer, config, &m, rng, backend)
    }

    /// A fit that starts from `m` (e.g. a refinement of an earlier fit under another loss), with
    /// a new optimiser and the generator seeded by `config.seed`.
    pub fn from_mixture(slicer: &'a dyn Slicer, config: FitConfig, m: &Mixture, backend: Backend) -> Result<Self> {
        config.check()?;
        let rng = Rng::new(config.seed);
        Self::starting_from(slicer, config, m, rng, backend)
    }

    fn starting_from(
        slicer: &'a dyn Slicer,
        config: FitConfig,
        m: &Mixture,
        rng: Rng,
        backend: Backend,
    ) -> Result<Self> {
        let params = Params::from_mixture(m)?;
        let adam = new_adam(&config, &params)?;
        let n = params.len();
        let state = FitState {
            format: FORMAT.into(),
            config,
            iteration: 0,
            params,
            adam,
            rng: rng.state(),
            grad_accum: vec![0.0; n],
            history: Vec::new(),
            done: false,
        };
        Self::with_state(slicer, state, backend)
    }

    /// Resumes from a checkpoint, which must have been written for the same configuration.
    pub fn resume(slicer: &'a dyn Slicer, config: &FitConfig, checkpoint: &Path, backend: Backend) -> Result<Self> {
        let bytes = std::fs::read(checkpoint).map_err(|e| GiloError::Io(e).in_file(checkpoint))?;
        let state: FitState = serde_json::from_slice(&bytes)
            .map_err(|e| GiloError::Format(format!("not a gilo fit checkpoint: {e}")).in_file(checkpoint))?;
        if state.format != FORMAT {
            return Err(GiloError::Format(format!("checkpoint format {:?}", state.format)).in_file(checkpoint));
        }
        if &state.config != config {
            return Err(GiloError::InvalidArgument(
                "the checkpoint was written with different fit settings (seed, budget, iterations, ...)".into(),
            )
            .in_file(checkpoint));
        }
        Self::with_state(slicer, state, backend)
    }

    fn with_state(slicer: &'a dyn Slicer, state: FitState, backend: Backend) -> Result<Self> {
        let kinds = slicer.kinds();
        let mut by_kind = vec![Vec::new(); kinds];
        for k in 0..slicer.count() {
            let kind = slicer.kind(k);
            by_kind
                .get_mut(kind)
                .ok_or_else(|| GiloError::InvalidArgument(format!("slice {k} is of kind {kind} of {kinds}")))?
                .push(k);
        }
        if slicer.count() == 0 || by_kind.iter().any(|v| v.is_empty()) {
            return Err(GiloError::InvalidArgument("the slicer has no slices of some kind".into()));
        }
        let tone = state.config.tone;
        let prepared = if slicer.keep_prepared() {
            (0..slicer.count()).map(|k| prepare(slicer, k, tone, backend)).collect::<Result<Vec<_>>>()?
        } else {
            Vec::new()
        };
        Ok(Self { prepared, by_kind, state, backend, slicer })
    }

    /// Slice `k`, prepared: kept from the start, or made now for a lazy slicer.
    fn prepared(&self, k: usize) -> Result<Cow<'_, Prepared>> {
        if k >= self.slicer.count() {
            return Err(GiloError::InvalidArgument(format!("no slice {k}")));
        }
        match self.prepared.get(k) {
            Some(p) => Ok(Cow::Borrowed(p)),
            None => prepare(self.slicer, k, self.state.config.tone, self.backend).map(Cow::Owned),
        }
    }

    /// The slices of one step, drawn by the configured [`SliceChoice`].
    fn draw_batch(&self, rng: &mut Rng) -> Vec<usize> {
        let cfg = &self.state.config;
        (0..cfg.batch)
            .map(|_| match cfg.slice_choice {
                SliceChoice::Uniform => rng.below(self.slicer.count()),
                SliceChoice::AlternateKinds => {
                    let kind = &self.by_kind[self.state.iteration % self.by_kind.len()];
                    kind[rng.below(kind.len())]
                }
            })
            .collect()
    }

    /// The current state (for inspection and tests).
    pub fn state(&self) -> &FitState {
        &self.state
    }

    /// The current mixture.
    pub fn mixture(&self) -> Result<Mixture> {
        self.state.params.to_mixture()
    }

    /// Renders slice `k` of the current mixture (linear values).
    pub fn render_slice(&self, k: usize) -> Result<Image> {
        render_prepared(&self.mixture()?, &*self.prepared(k)?)
    }

    /// The reference image of slice `k`.
    pub fn slice_reference(&self, k: usize) -> Result<Image> {
        Ok(self.prepared(k)?.slice.reference.clone())
    }

    /// PSNR (dB) of the tone-mapped values over all slices (see [`Evaluation`]).
    pub fn psnr(&self) -> Result<f64> {
        Ok(self.evaluate()?.psnr_db)
    }

    /// The errors of the current mixture over all slices (masked pixels only), slices rendered
    /// in parallel and accumulated in slice order.
    pub fn evaluate(&self) -> Result<Evaluation> {
        let tone = self.state.config.tone;
        let mixture = self.mixture()?;
        let sums = (0..self.slicer.count())
            .into_par_iter()
            .map(|k| {
                let p = self.prepared(k)?;
                let img = render_prepared(&mixture, &p)?;
                let c = p.slice.reference.channels;
                let mut s = [0.0f64; 5]; // tone SE, count, peak, linear SE, linear energy
                for (i, ((&r, &t), &x)) in img.data.iter().zip(&p.target).zip(&p.slice.reference.data).enumerate() {
                    let m = p.slice.mask.as_ref().map_or(1.0, |m| m[i / c] as f64);
                    s[0] += m * (tone.apply(r) as f64 - t as f64).powi(2);
                    s[1] += m;
                    s[2] = s[2].max(m * t.abs() as f64);
                    s[3] += m * (r as f64 - x as f64).powi(2);
                    s[4] += m * (x as f64).powi(2);
                }
                Ok(s)
            })
            .collect::<Result<Vec<_>>>()?;
        let mut t = [0.0f64; 5];
        for s in sums {
            t[0] += s[0];
            t[1] += s[1];
            t[2] = t[2].max(s[2]);
            t[3] += s[3];
            t[4] += s[4];
        }
        Ok(Evaluation {
            psnr_db: 10.0 * (t[2] * t[2] / (t[0] / t[1].max(1.0)).max(1e-300)).log10(),
            rel_l2: (t[3] / t[4].max(f64::MIN_POSITIVE)).sqrt(),
        })
    }

    /// Runs until finished or until `stop` is set; checkpoints go to `checkpoint` (atomically).
    pub fn run(
        &mut self,
        checkpoint: Option<&Path>,
        stop: &AtomicBool,
        progress: &mut dyn FnMut(&Progress),
    ) -> Result<Outcome> {
        let mut rng = Rng::new(self.state.rng);
        let mut last = self
            .state
            .history
            .iter()
            .rev()
            .find_map(|h| Some(Evaluation { psnr_db: h.psnr?, rel_l2: h.rel_l2.unwrap_or(f64::NAN) }));
        while !self.state.done && self.state.iteration < self.state.config.iterations {
            if stop.load(Ordering::SeqCst) {
                self.state.rng = rng.state();
                if let Some(path) = checkpoint {
                    self.write_checkpoint(path)?;
                }
                return Ok(Outcome::Interrupted);
            }
            let batch = self.draw_batch(&mut rng);
            let loss_value = self.step(&batch)?;
            self.state.iteration += 1;
            let it = self.state.iteration;
            let cfg = self.state.config.clone();
            let mut evaluation = None;
            if it.is_multiple_of(cfg.densify_every) || it == cfg.iterations {
                // A lazy slicer's slices are remade to be evaluated, so a fit of a fixed size
                // over one evaluates only at the end; targets need every evaluation.
                if it == cfg.iterations || cfg.budget.is_target() || self.slicer.keep_prepared() {
                    let e = self.evaluate()?;
                    evaluation = Some(e);
                    last = Some(e);
                    if cfg.budget.reached(&e) {
                        self.state.done = true;
                    }
                }
                if !self.state.done && it < cfg.iterations {
                    self.densify_and_prune()?;
                }
            }
            self.state.history.push(HistoryPoint {
                iteration: it,
                loss: loss_value,
                psnr: evaluation.map(|e| e.psnr_db),
                rel_l2: evaluation.map(|e| e.rel_l2),
                lobes: self.state.params.len(),
            });
            self.state.rng = rng.state();
            if cfg.checkpoint_every > 0
                && it.is_multiple_of(cfg.checkpoint_every)
                && let Some(path) = checkpoint
            {
                self.write_checkpoint(path)?;
            }
            progress(&Progress {
                iteration: it,
                iterations: cfg.iterations,
                loss: loss_value,
                psnr: last.map(|e| e.psnr_db),
                rel_l2: last.map(|e| e.rel_l2).filter(|v| v.is_finite()),
                lobes: self.state.params.len(),
            });
        }
        self.state.done = true;
        if let Some(path) = checkpoint {
            self.write_checkpoint(path)?;
        }
        Ok(Outcome::Finished)
    }

    /// One optimisation step on the mean loss of the slices in `batch` (evaluated in parallel,
    /// summed in batch order so the result does not depend on scheduling); returns that loss.
    fn step(&mut self, batch: &[usize]) -> Result<f64> {
        let per_slice = batch
            .par_iter()
            .map(|&k| slice_loss_and_grad(&self.state.params, &*self.prepared(k)?, &self.state.config))
            .collect::<Result<Vec<_>>>()?;
        let scale = 1.0 / batch.len() as f64;
        let mut value = 0.0;
        let mut grads = vec![0.0; self.state.params.data.len()];
        for (v, g, mean_grad_norms) in per_slice {
            value += v * scale;
            for (acc, x) in grads.iter_mut().zip(g) {
                *acc += x * scale;
            }
            for (acc, x) in self.state.grad_accum.iter_mut().zip(mean_grad_norms) {
                *acc += x;
            }
        }
        if grads.iter().any(|g| !g.is_finite()) {
            return Err(GiloError::NonFinite(format!("gradient at iteration {}", self.state.iteration)));
        }
        let means = self.state.params.group_range(Group::Mean);
        let before = self.state.params.data[means.clone()].to_vec();
        self.state.adam.step(&mut self.state.params.data, &grads)?;
        let dim = self.state.params.dim;
        for (mean, before) in self.state.params.data[means].chunks_exact_mut(dim).zip(before.chunks_exact(dim)) {
            self.slicer.wrap_mean(before, mean);
        }
        Ok(value)
    }

    /// The training loss on slice `k` and its gradient with respect to the parameter vector.
    pub fn loss_and_grad(&self, params: &Params, k: usize) -> Result<(f64, Vec<f64>)> {
        slice_loss_and_grad(params, &*self.prepared(k)?, &self.state.config).map(|(v, g, _)| (v, g))
    }

    /// Merges near-duplicate lobes, prunes negligible ones, then splits the lobes with the
    /// largest accumulated mean gradient: enough to refill a fixed budget, or a growth step under
    /// a target. Surviving lobes keep their optimiser moments; new ones start from zero.
    fn densify_and_prune(&mut self) -> Result<()> {
        let cfg = self.state.config.clone();
        if cfg.merge_relative > 0.0 {
            self.merge_near_duplicates(cfg.merge_relative)?;
        }
        let m = self.state.params.to_mixture()?;
        let largest = m.weights().iter().fold(0.0f64, |a, w| a.max(w.abs()));
        let mut keep = vec![true; m.len()];
        for i in density::negligible(&m, cfg.prune_relative * largest) {
            keep[i] = false;
        }
        if keep.iter().any(|k| !k) && keep.iter().any(|k| *k) {
            self.state.adam.retain_lobes(&keep, &mut self.state.params.data)?;
            self.state.grad_accum =
                self.state.grad_accum.iter().zip(&keep).filter(|(_, k)| **k).map(|(g, _)| *g).collect();
        }
        let n = self.state.params.len();
        let room = cfg.max_lobes().saturating_sub(n);
        let want = match cfg.budget {
            Budget::Lobes(_) => room,
            Budget::GrowTo(_) | Budget::TargetPsnr { .. } | Budget::TargetRelL2 { .. } => {
                ((n as f64 * cfg.grow_fraction).ceil() as usize).min(room)
            }
        };
        if want > 0 {
            let mut order: Vec<usize> = (0..n).collect();
            order.sort_by(|&a, &b| self.state.grad_accum[b].total_cmp(&self.state.grad_accum[a]).then(a.cmp(&b)));
            order.truncate(want.min(n));
            let m = self.state.params.to_mixture()?;
            let mut parents = Mixture::new(m.dim(), m.channels())?;
            for &i in &order {
                let l = m.lobe(i);
                parents.push(l.weight, l.mean, l.cov)?;
            }
            let (children, _) = density::split(&parents, &(0..parents.len()).collect::<Vec<_>>())?;
            let mut keep = vec![true; n];
            for &i in &order {
                keep[i] = false;
            }
            self.state.adam.retain_lobes(&keep, &mut self.state.params.data)?;
            let mut child_params = Params::with_weight_scale(&children, self.state.params.weight_scale)?;
            // Two children per parent, in order; each stays in its parent's periodic cell.
            let (means, dim) = (child_params.group_range(Group::Mean), child_params.dim);
            for (j, mean) in child_params.data[means].chunks_exact_mut(dim).enumerate() {
                self.slicer.wrap_mean(parents.lobe(j / 2).mean, mean);
            }
            self.state.adam.append_lobes(&child_params.data, &mut self.state.params.data)?;
        }
        self.state.grad_accum = vec![0.0; self.state.params.len()];
        Ok(())
    }

    /// Runnalls reduction with a cost threshold of `relative × Σ|w|`: every cluster of more than
    /// one lobe is replaced by its moment-matched merge.
    fn merge_near_duplicates(&mut self, relative: f64) -> Result<()> {
        let m = self.state.params.to_mixture()?;
        let total: f64 = m.weights().iter().map(|w| w.abs()).sum();
        let red = reduce_runnalls(&m, Target::MaxCost(relative * total), &RunnallsOptions::default())?;
        let mut members = vec![0usize; red.mixture.len()];
        for &a in &red.assignment {
            members[a] += 1;
        }
        if members.iter().all(|&k| k == 1) {
            return Ok(());
        }
        let keep: Vec<bool> = red.assignment.iter().map(|&a| members[a] == 1).collect();
        let mut merged = Mixture::new(m.dim(), m.channels())?;
        for (k, _) in members.iter().enumerate().filter(|(_, n)| **n > 1) {
            let l = red.mixture.lobe(k);
            merged.push(l.weight, l.mean, l.cov)?;
        }
        tracing::debug!(
            merged = keep.iter().filter(|k| !**k).count(),
            into = merged.len(),
            "merged near-duplicate lobes"
        );
        self.state.adam.retain_lobes(&keep, &mut self.state.params.data)?;
        let merged = Params::with_weight_scale(&merged, self.state.params.weight_scale)?;
        self.state.adam.append_lobes(&merged.data, &mut self.state.params.data)?;
        self.state.grad_accum = vec![0.0; self.state.params.len()];
        Ok(())
    }

    /// Writes the state atomically.
    pub fn write_checkpoint(&self, path: &Path) -> Result<()> {
        let located = |e: std::io::Error| GiloError::Io(e).in_file(path);
        let mut f = AtomicFile::create(path).map_err(located)?;
        serde_json::to_writer(&mut f, &self.state).map_err(|e| located(e.into()))?;
        f.write_all(b"\n").map_err(located)?;
        f.commit().map_err(located)
    }

    /// The backend in use.
    pub fn backend(&self) -> Backend {
        self.backend
    }
}

/// Slice `k` of `slicer` made ready to fit: its tone-mapped reference and render options.
fn prepare(slicer: &dyn Slicer, k: usize, tone: Tone, backend: Backend) -> Result<Prepared> {
    let slice = slicer.slice(k)?;
    let target = tone.map(&slice.reference.data);
    let mut options = RenderOptions::new(slice.reference.width, slice.reference.height, slice.domain);
    options.backend = backend;
    // Render as the reference was sampled (pixel averages, or point samples).
    options.filter = slice.filter;
    let mean_abs_reference =
        slice.reference.data.iter().map(|v| v.abs() as f64).sum::<f64>() / slice.reference.data.len().max(1) as f64;
    Ok(Prepared { slice, target, options, mean_abs_reference })
}

/// The slice of `m` that `p` describes, rendered as its reference was sampled.
fn render_prepared(m: &Mixture, p: &Prepared) -> Result<Image> {
    let (s, cache) = slice_forward(m, &p.slice.spec)?;
    render_mixture(&s, &masked_options(m, &cache, p).unwrap_or_else(|| p.options.clone()))
}

/// The render options of slice `p` with its lobe mask applied to the lobes `cache` sliced from
/// `m` (each takes its source lobe's id), or `None` when the slice has no lobe mask.
fn masked_options(m: &Mixture, cache: &SliceCache, p: &Prepared) -> Option<RenderOptions> {
    let lm = p.slice.lobe_mask.as_deref()?;
    let ids = cache.sources().iter().map(|&i| lm.id_of(m.lobe(i).mean[lm.axis])).collect();
    let (width, height) = (p.options.width, p.options.height);
    let mut options = p.options.clone();
    options.mask = Some(PatchMask { mask: MaskImage { width, height, ids: lm.pixels.clone() }, patch_ids: ids });
    Some(options)
}

/// The loss of one slice and its gradient by hand-written backward passes, in order: tone curve,
/// loss, rasteriser, slice (conditioning), parameterisation. Also returns each lobe's split score.
fn slice_loss_and_grad(params: &Params, p: &Prepared, cfg: &FitConfig) -> Result<(f64, Vec<f64>, Vec<f64>)> {
    let m = params.to_mixture()?;
    let (sliced, cache) = slice_forward(&m, &p.slice.spec)?;
    let masked = masked_options(&m, &cache, p);
    let options = masked.as_ref().unwrap_or(&p.options);
    let rendered = render_mixture(&sliced, options)?;
    let reference = &p.slice.reference;
    let shape =
        ImageShape { width: reference.width as usize, height: reference.height as usize, channels: reference.channels };
    let pred = cfg.tone.map(&rendered.data);
    let kind = match cfg.objective {
        Objective::L1DSsim => LossKind::L1DSsim { lambda: cfg.dssim_lambda, ssim: Default::default() },
        Objective::L2 => LossKind::L2,
    };
    let mask = p.slice.mask.as_deref().map(Mask::F32);
    let out = loss(&kind, shape, &pred, &p.target, mask)?;
    let mut value = out.value;
    let mut dimg: Vec<f32> = out.grad.iter().zip(&rendered.data).map(|(g, &x)| g * cfg.tone.derivative(x)).collect();
    if cfg.tone != Tone::Linear && cfg.linear_l1 > 0.0 {
        let anchor = loss(&LossKind::L1, shape, &rendered.data, &reference.data, mask)?;
        let scale = cfg.linear_l1 / p.mean_abs_reference.max(f64::MIN_POSITIVE);
        value += scale * anchor.value;
        for (d, g) in dimg.iter_mut().zip(&anchor.grad) {
            *d += (scale * *g as f64) as f32;
        }
    }
    let dimg = Image::from_data(reference.width, reference.height, reference.channels, dimg)?;
    let lg = render_backward(&sliced, options, &dimg)?;
    let upstream = MixtureGrad { weight: lg.weight, mean: lg.mean, cov: lg.cov };
    let g_mix = slice_backward(&m, &cache, &upstream)?;
    // Split score: the mean gradient in the lobe's own whitened frame, ‖Lᵀ ∂L/∂μ‖ (the loss change
    // per one-σ move), so small bright lobes do not monopolise densification.
    let d = m.dim();
    let mut l = vec![0.0; d * d];
    let norms = g_mix
        .mean
        .chunks_exact(d)
        .enumerate()
        .map(|(i, g)| {
            params.cholesky(i, &mut l);
            (0..d).map(|c| (c..d).map(|r| l[r * d + c] * g[r]).sum::<f64>().powi(2)).sum::<f64>().sqrt()
        })
        .collect();
    Ok((value, params.backward(&g_mix), norms))
}

/// A fresh optimiser for `params`: one group per parameter kind, each decaying log-linearly to
/// `lr_final_factor` over the run (every group's parameters are unitless; see [`Params`]).
fn new_adam(cfg: &FitConfig, params: &Params) -> Result<Adam> {
    let n = params.len();
    let schedule = Schedule::ExponentialTo { final_factor: cfg.lr_final_factor, steps: cfg.iterations as u64 };
    let groups = [
        ("weight", cfg.lr_weight, Group::Weight),
        ("mean", cfg.lr_mean, Group::Mean),
        ("cholesky", cfg.lr_cholesky, Group::Cholesky),
    ]
    .into_iter()
    .map(|(name, lr, g)| ParamGroup::per_lobe(name, lr, params.group_stride(g), n).with_schedule(schedule))
    .collect();
    Adam::new(AdamConfig::default(), groups)
}

/// The default checkpoint path beside an output file: `OUT.checkpoint.json`.
pub fn checkpoint_path(output: &Path) -> PathBuf {
    let mut name = output.file_name().map(|n| n.to_os_string()).unwrap_or_default();
    name.push(".checkpoint.json");
    output.with_file_name(name)
}
