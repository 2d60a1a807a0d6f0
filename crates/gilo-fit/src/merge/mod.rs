//! Mixture reduction: moment-preserving merges, Runnalls' greedy reduction over k-nearest-
//! neighbour candidates, and Goldberger–Roweis iterative clustering, on any
//! [`gilo_core::Mixture`] of dimension 1..=8.
//!
//! **Signs and channels.** A lobe's *mass* is `a = Σ_c |w_c|` and its *sign* is that of
//! `Σ_c w_c` (zero counts as positive). Only lobes of the same sign are merged, so positive and
//! negative lobes never cancel inside a merged lobe. A merge adds the weights channel by channel
//! (`w = w₁ + w₂`, so every channel's integral is preserved exactly) and moment-matches mean and
//! covariance with the masses `a` as weights. For a single non-negative channel this is the
//! exact moment-preserving merge; for several channels it preserves each channel's moments
//! exactly when the lobes share one colour (proportional weights), and is the mass-weighted
//! compromise otherwise. Zero-mass lobes merge at zero cost.
//!
//! **Costs** are in mass × nats (Runnalls' bound scales with the masses): a threshold for
//! [`Target::MaxCost`] is best given relative to the total mass, e.g. `1e-4 · Σ a`.

mod goldberger;
mod kdtree;
mod lobes;
mod runnalls;

use gilo_core::linalg::MAX_DIM;
use gilo_core::mixture::check_dim;
use gilo_core::{GiloError, Lobe, Mixture, Result};
use lobes::LobeSet;

/// An owned lobe: `channels` weights, a mean and a row-major covariance.
#[derive(Debug, Clone, PartialEq)]
pub struct OwnedLobe {
    /// Weights per channel.
    pub weight: Vec<f64>,
    /// Mean (`dim` values).
    pub mean: Vec<f64>,
    /// Covariance (`dim × dim`, row-major).
    pub cov: Vec<f64>,
}

/// Where a reduction stops.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Target {
    /// Merge until at most this many lobes remain (≥ 1; a count ≥ N leaves the mixture as is).
    Count(usize),
    /// Merge while the cheapest candidate merge costs at most this (Runnalls bound, mass × nats):
    /// a reduction to a target error rather than a count.
    MaxCost(f64),
}

/// Options of [`reduce_runnalls`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunnallsOptions {
    /// Candidate partners per lobe, `k` (default 12); `k ≥ N − 1` is the exact greedy.
    pub neighbours: usize,
}

impl Default for RunnallsOptions {
    fn default() -> Self {
        Self { neighbours: 12 }
    }
}

/// How [`reduce_goldberger`] picks its starting clusters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GrInit {
    /// The Runnalls reduction to the same count (deterministic, `O(N k log N)`).
    Runnalls(RunnallsOptions),
    /// k-means++ seeding on the scaled means with the seeded [`gilo_core::synthetic::Rng`]
    /// (`O(N·M)`: for small problems).
    KMeansPlusPlus {
        /// Seed of the generator.
        seed: u64,
    },
}

/// Options of [`reduce_goldberger`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GoldbergerOptions {
    /// Assignment/refit rounds at most (default 20).
    pub max_iters: usize,
    /// Stop when the objective falls by less than `tol · J` in a round (default 1e-9).
    pub tol: f64,
    /// Clusters scored per component besides its own: `Some(k)` nearest by mean (default 8),
    /// `None` for all clusters (the paper's `O(N·M)` assignment).
    pub candidates: Option<usize>,
    /// Starting clusters (default Runnalls).
    pub init: GrInit,
}

impl Default for GoldbergerOptions {
    fn default() -> Self {
        Self { max_iters: 20, tol: 1e-9, candidates: Some(8), init: GrInit::Runnalls(RunnallsOptions::default()) }
    }
}

/// A reduced mixture and how it came about.
#[derive(Debug, Clone)]
pub struct Reduction {
    /// The reduced mixture (same dim, channels, `out_dim` and metadata as the input).
    pub mixture: Mixture,
    /// For each input lobe, the index of the output lobe it ended in.
    pub assignment: Vec<usize>,
    /// Runnalls: the cost `B` of each merge, in order (empty for Goldberger–Roweis).
    pub merge_costs: Vec<f64>,
    /// Goldberger–Roweis: the objective `Σ_i a_i KL(f_i ‖ g_π(i))` after each refit, starting
    /// with the initial clusters (empty for Runnalls).
    pub objective_history: Vec<f64>,
}

/// The moment-preserving merge of `lobes` (one or more, same dim and channels):
/// `w = Σ w_k`, `μ = Σ a_k μ_k / a`, `Σ = Σ a_k (Σ_k + (μ_k − μ)(μ_k − μ)ᵀ) / a`, with masses
/// `a_k = Σ_c |w_kc|` (equal masses when all are zero).
pub fn merge_lobes(lobes: &[Lobe<'_>]) -> Result<OwnedLobe> {
    let set = lobe_set(lobes)?;
    let (c, d) = (set.channels, set.dim);
    let mut out = OwnedLobe { weight: vec![0.0; c], mean: vec![0.0; d], cov: vec![0.0; d * d] };
    let members: Vec<usize> = (0..set.len()).collect();
    set.merged_into(&members, &mut out.weight, &mut out.mean, &mut out.cov);
    Ok(out)
}

/// Runnalls' (2007) merge cost, an upper bound on `KL(before ‖ after)` for merging two lobes:
/// `B(i, j) = ½ [(a_i + a_j) ln|Σ_ij| − a_i ln|Σ_i| − a_j ln|Σ_j|]`, `Σ_ij` the merged covariance.
pub fn merge_cost(a: Lobe<'_>, b: Lobe<'_>) -> Result<f64> {
    Ok(lobe_set(&[a, b])?.pair_cost(0, 1))
}

/// `KL(N(μ_p, Σ_p) ‖ N(μ_q, Σ_q))` of two lobes' normalised Gaussians (weights ignored).
pub fn kl_divergence(p: Lobe<'_>, q: Lobe<'_>) -> Result<f64> {
    let set = lobe_set(&[p, q])?;
    Ok(set.kl_to(0, &set, 1))
}

/// Runnalls (2007) greedy reduction: repeatedly merges the candidate pair of least cost
/// [`merge_cost`] among each lobe's `k` nearest same-sign neighbours, until `target`.
/// `O(N k log N)` time and `O(N k)` memory.
pub fn reduce_runnalls(m: &Mixture, target: Target, opts: &RunnallsOptions) -> Result<Reduction> {
    runnalls::reduce(m, target, opts)
}

/// Goldberger & Roweis (2005) clustering to at most `target` lobes: alternate the KL-optimal
/// assignment of components to same-sign clusters and moment-matching refits, from
/// `opts.init`, until no component moves, the objective stalls or `max_iters`. Clusters that
/// lose all members are dropped, so the result can have fewer than `target` lobes.
pub fn reduce_goldberger(m: &Mixture, target: usize, opts: &GoldbergerOptions) -> Result<Reduction> {
    goldberger::reduce(m, target, opts)
}

/// Checks and gathers loose lobes into a [`LobeSet`].
fn lobe_set(lobes: &[Lobe<'_>]) -> Result<LobeSet> {
    let first = lobes.first().ok_or_else(|| GiloError::InvalidArgument("no lobes given".into()))?;
    let (c, d) = (first.weight.len(), first.mean.len());
    check_dim(d)?;
    if c == 0 {
        return Err(GiloError::InvalidArgument("lobes need at least one weight channel".into()));
    }
    debug_assert!(d <= MAX_DIM);
    let mut set = LobeSet::new(d, c);
    for (i, l) in lobes.iter().enumerate() {
        if l.weight.len() != c || l.mean.len() != d || l.cov.len() != d * d {
            return Err(GiloError::Dimension(format!("lobe {i} does not match lobe 0's dim {d} and {c} channels")));
        }
        if l.weight.iter().chain(l.mean).any(|v| !v.is_finite()) {
            return Err(GiloError::NonFinite(format!("lobe {i}: weight or mean is not finite")));
        }
        gilo_core::linalg::check_spd(l.cov, d).map_err(|why| GiloError::NotSpd { index: i, why })?;
        set.push(l.weight, l.mean, l.cov)?;
    }
    Ok(set)
}
