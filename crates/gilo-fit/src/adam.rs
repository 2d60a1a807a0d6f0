//! Adam (Kingma & Ba 2015) over named parameter groups, each with its own learning rate and
//! decay schedule, with a serialisable state that resumes bit-exactly and follows the lobe set
//! through densify / prune / merge.
//!
//! **Layout.** The parameter vector is the concatenation of the groups in order (group-major):
//! e.g. `[all weights | all means | all Cholesky factors]`. A group with `lobe_stride = s > 0`
//! holds `s` values per lobe, lobe after lobe, so its length is `s · n_lobes`; a group with
//! `lobe_stride = 0` holds global parameters that lobe edits leave alone.
//!
//! **Update** at step `t = 1, 2, …` for gradient `g`:
//! `m ← β1 m + (1 − β1) g`, `v ← β2 v + (1 − β2) g²`, `m̂ = m / (1 − β1ᵗ)`, `v̂ = v / (1 − β2ᵗ)`,
//! `θ ← θ − η_t m̂ / (√v̂ + ε)` with `η_t = lr · schedule(t − 1)`.
//!
//! **Resizing.** Removed lobes drop their moments; appended lobes start with zero moments while
//! the step count (and so the bias correction) stays global, as 3DGS does when it densifies.

use gilo_core::{GiloError, Result};
use serde::{Deserialize, Serialize};
use std::ops::Range;

/// A learning-rate schedule: the factor applied to a group's base rate after `t` steps.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub enum Schedule {
    /// `factor(t) = 1`.
    #[default]
    Constant,
    /// Exponential decay `factor(t) = γᵗ`.
    Exponential {
        /// Per-step factor γ ∈ (0, 1].
        gamma: f64,
    },
    /// Log-linear decay from 1 to `final_factor` over `steps` steps, then held:
    /// `factor(t) = final_factor^(min(t, steps)/steps)` (the 3DGS position schedule).
    ExponentialTo {
        /// Factor reached at `steps`.
        final_factor: f64,
        /// Length of the decay.
        steps: u64,
    },
    /// Cosine annealing to a floor (Loshchilov & Hutter 2017):
    /// `factor(t) = floor + (1 − floor) · ½ (1 + cos(π min(t, steps)/steps))`.
    Cosine {
        /// Length of the decay.
        steps: u64,
        /// Factor held after `steps`, in [0, 1].
        floor: f64,
    },
}

impl Schedule {
    /// The learning-rate factor after `t` completed steps.
    pub fn factor(&self, t: u64) -> f64 {
        match *self {
            Schedule::Constant => 1.0,
            Schedule::Exponential { gamma } => gamma.powf(t as f64),
            Schedule::ExponentialTo { final_factor, steps } => final_factor.powf(progress(t, steps)),
            Schedule::Cosine { steps, floor } => {
                floor + (1.0 - floor) * 0.5 * (1.0 + (std::f64::consts::PI * progress(t, steps)).cos())
            }
        }
    }

    fn check(&self) -> Result<()> {
        let ok = match *self {
            Schedule::Constant => true,
            Schedule::Exponential { gamma } => gamma > 0.0 && gamma <= 1.0,
            Schedule::ExponentialTo { final_factor, .. } => final_factor > 0.0 && final_factor.is_finite(),
            Schedule::Cosine { floor, .. } => (0.0..=1.0).contains(&floor),
        };
        if ok { Ok(()) } else { Err(GiloError::InvalidArgument(format!("bad learning-rate schedule {self:?}"))) }
    }
}

/// `min(t, steps) / steps`, with a zero-length schedule already finished.
fn progress(t: u64, steps: u64) -> f64 {
    if steps == 0 { 1.0 } else { t.min(steps) as f64 / steps as f64 }
}

/// One named parameter group: a contiguous slice of the parameter vector with its own rate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParamGroup {
    /// Name (e.g. "weight", "mean", "cholesky").
    pub name: String,
    /// Base learning rate.
    pub lr: f64,
    /// Number of parameters in the group.
    pub len: usize,
    /// Parameters per lobe (0: global parameters, untouched by lobe edits).
    pub lobe_stride: usize,
    /// Decay of the learning rate.
    pub schedule: Schedule,
}

impl ParamGroup {
    /// A per-lobe group of `n_lobes · lobe_stride` parameters with a constant rate.
    pub fn per_lobe(name: &str, lr: f64, lobe_stride: usize, n_lobes: usize) -> Self {
        Self { name: name.into(), lr, len: lobe_stride * n_lobes, lobe_stride, schedule: Schedule::Constant }
    }

    /// The same group with `schedule`.
    pub fn with_schedule(mut self, schedule: Schedule) -> Self {
        self.schedule = schedule;
        self
    }
}

/// Adam's hyper-parameters `β1`, `β2`, `ε` (defaults 0.9, 0.999, 1e-8 as in Kingma & Ba).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AdamConfig {
    /// First-moment decay β1 ∈ [0, 1).
    pub beta1: f64,
    /// Second-moment decay β2 ∈ [0, 1).
    pub beta2: f64,
    /// Denominator guard ε > 0.
    pub eps: f64,
}

impl Default for AdamConfig {
    fn default() -> Self {
        Self { beta1: 0.9, beta2: 0.999, eps: 1e-8 }
    }
}

/// The optimiser and its whole state (moments, step count, groups): serialise it to checkpoint,
/// deserialise it to resume with identical bits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Adam {
    config: AdamConfig,
    groups: Vec<ParamGroup>,
    m: Vec<f64>,
    v: Vec<f64>,
    t: u64,
}

impl Adam {
    /// A fresh optimiser (zero moments, step 0) over `groups`, laid out in order.
    ///
    /// Errors: no groups, an empty or duplicate name, a non-finite or negative rate, bad β or ε,
    /// a bad schedule, a per-lobe group whose length is not a multiple of its stride, or per-lobe
    /// groups that disagree on the lobe count.
    pub fn new(config: AdamConfig, groups: Vec<ParamGroup>) -> Result<Self> {
        check_config(&config)?;
        check_groups(&groups)?;
        let n = groups.iter().map(|g| g.len).sum();
        Ok(Self { config, groups, m: vec![0.0; n], v: vec![0.0; n], t: 0 })
    }

    /// Total number of parameters.
    pub fn len(&self) -> usize {
        self.m.len()
    }

    /// True when there are no parameters.
    pub fn is_empty(&self) -> bool {
        self.m.is_empty()
    }

    /// Steps taken so far.
    pub fn steps(&self) -> u64 {
        self.t
    }

    /// The hyper-parameters.
    pub fn config(&self) -> &AdamConfig {
        &self.config
    }

    /// The groups, in layout order.
    pub fn groups(&self) -> &[ParamGroup] {
        &self.groups
    }

    /// Sets the base learning rate of group `name` (its schedule still applies).
    pub fn set_lr(&mut self, name: &str, lr: f64) -> Result<()> {
        if !(lr.is_finite() && lr >= 0.0) {
            return Err(GiloError::InvalidArgument(format!("learning rate must be finite and ≥ 0, got {lr}")));
        }
        let i = self.group_index(name)?;
        self.groups[i].lr = lr;
        Ok(())
    }

    /// The slice of the parameter vector that group `name` occupies.
    pub fn group_range(&self, name: &str) -> Result<Range<usize>> {
        let i = self.group_index(name)?;
        Ok(self.ranges()[i].clone())
    }

    /// The learning rate group `name` will use at the next step.
    pub fn current_lr(&self, name: &str) -> Result<f64> {
        let g = &self.groups[self.group_index(name)?];
        Ok(g.lr * g.schedule.factor(self.t))
    }

    /// The first and second moments `(m, v)`, laid out like the parameters.
    pub fn moments(&self) -> (&[f64], &[f64]) {
        (&self.m, &self.v)
    }

    /// The lobe count the per-lobe groups describe (`None` when there is no per-lobe group).
    pub fn lobe_count(&self) -> Option<usize> {
        lobe_count(&self.groups)
    }

    /// One Adam step: updates `params` in place from `grads` (see the module docs).
    ///
    /// Errors (leaving the state untouched): lengths that differ from [`Adam::len`], or a
    /// non-finite gradient.
    pub fn step(&mut self, params: &mut [f64], grads: &[f64]) -> Result<()> {
        if params.len() != self.len() || grads.len() != self.len() {
            return Err(GiloError::Dimension(format!(
                "Adam holds {} parameters, got {} parameters and {} gradients",
                self.len(),
                params.len(),
                grads.len()
            )));
        }
        if let Some(i) = grads.iter().position(|g| !g.is_finite()) {
            return Err(GiloError::NonFinite(format!("gradient {i} is {}", grads[i])));
        }
        let AdamConfig { beta1, beta2, eps } = self.config;
        let t = self.t + 1;
        let (bc1, bc2) = (1.0 - beta1.powf(t as f64), 1.0 - beta2.powf(t as f64));
        for (group, range) in self.groups.iter().zip(self.ranges()) {
            let lr = group.lr * group.schedule.factor(self.t);
            let (m, v) = (&mut self.m[range.clone()], &mut self.v[range.clone()]);
            for (((p, g), m), v) in params[range.clone()].iter_mut().zip(&grads[range]).zip(m).zip(v) {
                *m = beta1 * *m + (1.0 - beta1) * g;
                *v = beta2 * *v + (1.0 - beta2) * g * g;
                *p -= lr * (*m / bc1) / ((*v / bc2).sqrt() + eps);
            }
        }
        self.t = t;
        Ok(())
    }

    /// Keeps the lobes with `keep[i] = true` in every per-lobe group, in `params` and in the
    /// moments alike; global groups are untouched.
    ///
    /// Errors: no per-lobe group, `keep.len()` not the lobe count, or `params.len()` not
    /// [`Adam::len`].
    pub fn retain_lobes(&mut self, keep: &[bool], params: &mut Vec<f64>) -> Result<()> {
        let n = self.require_lobes(params.len())?;
        if keep.len() != n {
            return Err(GiloError::Dimension(format!("keep mask has {} entries for {n} lobes", keep.len())));
        }
        let kept = keep.iter().filter(|k| **k).count();
        for data in [&mut self.m, &mut self.v, params] {
            *data = edit_lobes(&self.groups, data, |g, block, out| {
                for (lobe, _) in block.chunks_exact(g.lobe_stride).zip(keep).filter(|(_, k)| **k) {
                    out.extend_from_slice(lobe);
                }
            });
        }
        set_lobe_count(&mut self.groups, kept);
        Ok(())
    }

    /// Appends lobes: `new_params` holds, group by group in layout order, `n · lobe_stride`
    /// values for each per-lobe group (so its length is `n · Σ lobe_stride`). The new lobes get
    /// zero moments.
    pub fn append_lobes(&mut self, new_params: &[f64], params: &mut Vec<f64>) -> Result<()> {
        let n = self.require_lobes(params.len())?;
        let stride: usize = self.groups.iter().map(|g| g.lobe_stride).sum();
        if !new_params.len().is_multiple_of(stride) {
            return Err(GiloError::Dimension(format!(
                "{} new values is not a whole number of lobes of {stride} parameters",
                new_params.len()
            )));
        }
        let added = new_params.len() / stride;
        let zeros = vec![0.0; new_params.len()];
        for (data, extra) in [(&mut self.m, &zeros[..]), (&mut self.v, &zeros[..]), (params, new_params)] {
            let mut offset = 0;
            *data = edit_lobes(&self.groups, data, |g, block, out| {
                out.extend_from_slice(block);
                let len = added * g.lobe_stride;
                out.extend_from_slice(&extra[offset..offset + len]);
                offset += len;
            });
        }
        set_lobe_count(&mut self.groups, n + added);
        Ok(())
    }

    /// The lobe count, after checking that per-lobe groups exist and `params_len` fits.
    fn require_lobes(&self, params_len: usize) -> Result<usize> {
        if params_len != self.len() {
            return Err(GiloError::Dimension(format!("Adam holds {} parameters, got {params_len}", self.len())));
        }
        self.lobe_count().ok_or_else(|| GiloError::InvalidArgument("no per-lobe parameter group".into()))
    }

    fn group_index(&self, name: &str) -> Result<usize> {
        self.groups
            .iter()
            .position(|g| g.name == name)
            .ok_or_else(|| GiloError::InvalidArgument(format!("no parameter group named {name:?}")))
    }

    fn ranges(&self) -> Vec<Range<usize>> {
        let mut start = 0;
        self.groups
            .iter()
            .map(|g| {
                start += g.len;
                start - g.len..start
            })
            .collect()
    }
}

/// Rebuilds a group-major vector: global groups are copied, per-lobe groups go through `edit`
/// (which receives the group, its current block, and the output to extend).
fn edit_lobes(
    groups: &[ParamGroup],
    data: &[f64],
    mut edit: impl FnMut(&ParamGroup, &[f64], &mut Vec<f64>),
) -> Vec<f64> {
    let mut out = Vec::with_capacity(data.len());
    let mut start = 0;
    for g in groups {
        let block = &data[start..start + g.len];
        if g.lobe_stride == 0 {
            out.extend_from_slice(block);
        } else {
            edit(g, block, &mut out);
        }
        start += g.len;
    }
    out
}

fn set_lobe_count(groups: &mut [ParamGroup], n: usize) {
    for g in groups.iter_mut().filter(|g| g.lobe_stride > 0) {
        g.len = g.lobe_stride * n;
    }
}

fn lobe_count(groups: &[ParamGroup]) -> Option<usize> {
    groups.iter().find(|g| g.lobe_stride > 0).map(|g| g.len / g.lobe_stride)
}

fn check_config(c: &AdamConfig) -> Result<()> {
    let beta = |b: f64| (0.0..1.0).contains(&b);
    if beta(c.beta1) && beta(c.beta2) && c.eps > 0.0 && c.eps.is_finite() {
        Ok(())
    } else {
        Err(GiloError::InvalidArgument(format!("Adam needs β1, β2 in [0, 1) and ε > 0, got {c:?}")))
    }
}

fn check_groups(groups: &[ParamGroup]) -> Result<()> {
    if groups.is_empty() {
        return Err(GiloError::InvalidArgument("Adam needs at least one parameter group".into()));
    }
    for (i, g) in groups.iter().enumerate() {
        if g.name.is_empty() || groups[..i].iter().any(|h| h.name == g.name) {
            return Err(GiloError::InvalidArgument(format!("group names must be non-empty and unique: {:?}", g.name)));
        }
        if !(g.lr.is_finite() && g.lr >= 0.0) {
            return Err(GiloError::InvalidArgument(format!("group {:?}: learning rate {}", g.name, g.lr)));
        }
        g.schedule.check()?;
        if g.lobe_stride > 0 && !g.len.is_multiple_of(g.lobe_stride) {
            return Err(GiloError::Dimension(format!(
                "group {:?}: {} parameters is not a multiple of the lobe stride {}",
                g.name, g.len, g.lobe_stride
            )));
        }
    }
    let n = lobe_count(groups);
    if let Some(bad) = groups.iter().find(|g| g.lobe_stride > 0 && Some(g.len / g.lobe_stride) != n) {
        return Err(GiloError::Dimension(format!("group {:?} disagrees on the lobe count", bad.name)));
    }
    Ok(())
}
