//! Culling of negligible pairs in apply and compose, with an honest bound on what it drops.
//!
//! A pair's exact mass is `w_a w_b N(m_b; m_a, K_a + K_b)` (MATH.md §2), and the L1 error of
//! dropping a set of pairs is at most the sum of their |mass|. [`CullIndex`] is a kd-tree over
//! the left side's key means whose nodes carry conservative bounds, so whole groups of distant
//! pairs are skipped without being touched, and no pair above the threshold is ever skipped.

use crate::error::{GiloError, Result};
use crate::linalg::{self, LN_2PI, MAX_DIM};
use crate::pairwise::PairSide;
use serde_json::{Value, json};

/// Which pairs to drop.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct CullPolicy {
    /// Drop every pair whose exact |mass| is ≤ this in every channel (`--cull-mass`).
    pub mass_eps: Option<f64>,
    /// Drop pairs whose K-σ boxes do not overlap (`--cull-sigma`, the paper's §5.1 test).
    ///
    /// The K-σ region of a key marginal is bounded by its axis-aligned box
    /// `|y_k − m_k| ≤ K √Σ_kk`; a pair is kept when the two boxes overlap on every axis. In 1D
    /// this is exactly the paper's interval-overlap test.
    pub sigma_k: Option<f64>,
}

impl CullPolicy {
    /// No culling: every pair is emitted.
    pub const NONE: CullPolicy = CullPolicy { mass_eps: None, sigma_k: None };

    /// True when any rule is set.
    pub fn is_active(&self) -> bool {
        self.mass_eps.is_some() || self.sigma_k.is_some()
    }

    /// Rejects negative or non-finite thresholds.
    pub fn check(&self) -> Result<()> {
        if let Some(e) = self.mass_eps
            && !(e >= 0.0 && e.is_finite())
        {
            return Err(GiloError::InvalidArgument(format!("cull mass {e} must be finite and ≥ 0")));
        }
        if let Some(k) = self.sigma_k
            && !(k > 0.0 && k.is_finite())
        {
            return Err(GiloError::InvalidArgument(format!("cull sigma {k} must be finite and > 0")));
        }
        Ok(())
    }
}

/// What a pairwise operation did, with a bound on the L1 error culling introduced.
#[derive(Debug, Clone, PartialEq)]
pub struct CullStats {
    /// I·J, the number of pairs before culling.
    pub pairs_total: u64,
    /// Pairs whose mass was computed (the rest were skipped by the index).
    pub pairs_evaluated: u64,
    /// Pairs emitted as output lobes.
    pub pairs_kept: u64,
    /// Σ |mass| of evaluated pairs that were dropped, per channel (exact).
    pub dropped_mass_exact: Vec<f64>,
    /// An upper bound on Σ |mass| of all dropped pairs, per channel: the exact part plus the
    /// index's bound for the pairs it skipped. `‖u − û‖₁ ≤ dropped_mass_bound`.
    pub dropped_mass_bound: Vec<f64>,
}

impl CullStats {
    pub(crate) fn new(channels: usize, pairs_total: u64) -> Self {
        Self {
            pairs_total,
            pairs_evaluated: 0,
            pairs_kept: 0,
            dropped_mass_exact: vec![0.0; channels],
            dropped_mass_bound: vec![0.0; channels],
        }
    }

    pub(crate) fn add_skipped_bound(&mut self, bound: f64) {
        for b in &mut self.dropped_mass_bound {
            *b += bound;
        }
    }

    pub(crate) fn add_item(&mut self, evaluated: u64, kept: u64, dropped_exact: &[f64]) {
        self.pairs_evaluated += evaluated;
        self.pairs_kept += kept;
        for ((e, b), d) in self.dropped_mass_exact.iter_mut().zip(&mut self.dropped_mass_bound).zip(dropped_exact) {
            *e += d;
            *b += d;
        }
    }

    /// The statistics of several operations together (e.g. the charts of one relighting):
    /// counts and per-channel masses summed, so the bound still holds for their union.
    pub fn sum<'a>(channels: usize, parts: impl IntoIterator<Item = &'a CullStats>) -> Result<CullStats> {
        let mut total = CullStats::new(channels, 0);
        for s in parts {
            if s.dropped_mass_exact.len() != channels {
                return Err(GiloError::Dimension(format!(
                    "culling statistics of {} channels added to {channels}",
                    s.dropped_mass_exact.len()
                )));
            }
            total.pairs_total += s.pairs_total;
            total.add_item(s.pairs_evaluated, s.pairs_kept, &s.dropped_mass_exact);
            for (b, (x, e)) in
                total.dropped_mass_bound.iter_mut().zip(s.dropped_mass_bound.iter().zip(&s.dropped_mass_exact))
            {
                *b += x - e;
            }
        }
        Ok(total)
    }

    /// The statistics as JSON, for an output file's metadata.
    pub fn to_json(&self, policy: &CullPolicy) -> Value {
        json!({
            "cull_mass": policy.mass_eps,
            "cull_sigma": policy.sigma_k,
            "pairs_total": self.pairs_total,
            "pairs_evaluated": self.pairs_evaluated,
            "pairs_kept": self.pairs_kept,
            "dropped_mass_exact": self.dropped_mass_exact,
            "dropped_mass_bound": self.dropped_mass_bound,
        })
    }
}

/// Conservative summary of one key marginal `(m, K)` with weight `w`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct KeyBounds {
    dim: usize,
    mean: [f64; MAX_DIM],
    /// `√K_kk` per axis.
    half_width: [f64; MAX_DIM],
    /// Lower bound on λ_min(K) (0 for a point mass).
    lambda_min: f64,
    /// Upper bound on λ_max(K).
    lambda_max: f64,
    /// `|K|^(-1/2)` (∞ for a point mass).
    inv_sqrt_det: f64,
    /// `max_c |w_c|`.
    abs_weight: f64,
}

impl KeyBounds {
    pub(crate) fn new(mean: &[f64], cov: &[f64], weight: &[f64]) -> Self {
        let d = mean.len();
        let mut b = Self {
            dim: d,
            mean: [0.0; MAX_DIM],
            half_width: [0.0; MAX_DIM],
            lambda_min: 0.0,
            lambda_max: (0..d).map(|k| cov[k * d + k]).sum(),
            inv_sqrt_det: f64::INFINITY,
            abs_weight: weight.iter().fold(0.0, |m, w| m.max(w.abs())),
        };
        b.mean[..d].copy_from_slice(mean);
        for k in 0..d {
            b.half_width[k] = cov[k * d + k].max(0.0).sqrt();
        }
        let mut l = [0.0; MAX_DIM * MAX_DIM];
        l[..d * d].copy_from_slice(cov);
        if linalg::cholesky_in_place(&mut l, d) {
            let (lo, hi) = linalg::eigen_bounds_from_cholesky(&l, d);
            b.lambda_min = lo;
            b.lambda_max = hi;
            b.inv_sqrt_det = (-0.5 * linalg::log_det_from_cholesky(&l, d)).exp();
        }
        b
    }

    /// The K-σ axis-aligned boxes of the two marginals overlap on every axis.
    pub(crate) fn sigma_boxes_overlap(&self, other: &KeyBounds, k: f64) -> bool {
        (0..self.dim).all(|a| (self.mean[a] - other.mean[a]).abs() <= k * (self.half_width[a] + other.half_width[a]))
    }
}

/// Aggregate bounds of a kd-tree node over the left key marginals it holds.
#[derive(Debug, Clone)]
struct Node {
    lo: [f64; MAX_DIM],
    hi: [f64; MAX_DIM],
    max_half_width: [f64; MAX_DIM],
    min_lambda_min: f64,
    max_lambda_max: f64,
    max_abs_weight: f64,
    /// `max_i |w_i| |K_i|^(-1/2)`.
    max_weight_inv_sqrt_det: f64,
    start: usize,
    end: usize,
    children: Option<(usize, usize)>,
}

/// Leaves hold at most this many lobes.
const LEAF_SIZE: usize = 8;

/// A kd-tree over the left side's key means with conservative per-node bounds.
#[derive(Debug)]
pub(crate) struct CullIndex {
    policy: CullPolicy,
    dim: usize,
    order: Vec<u32>,
    bounds: Vec<KeyBounds>,
    nodes: Vec<Node>,
}

impl CullIndex {
    /// Builds the index in O(n log n).
    pub(crate) fn build(left: &PairSide, policy: &CullPolicy) -> Self {
        let bounds: Vec<KeyBounds> = (0..left.len).map(|i| left.key_bounds(i)).collect();
        let mut ix = Self {
            policy: *policy,
            dim: left.key_dim,
            order: (0..left.len as u32).collect(),
            bounds,
            nodes: Vec::new(),
        };
        if left.len > 0 {
            ix.build_node(0, left.len);
        }
        ix
    }

    fn build_node(&mut self, start: usize, end: usize) -> usize {
        let d = self.dim;
        let mut node = Node {
            lo: [f64::INFINITY; MAX_DIM],
            hi: [f64::NEG_INFINITY; MAX_DIM],
            max_half_width: [0.0; MAX_DIM],
            min_lambda_min: f64::INFINITY,
            max_lambda_max: 0.0,
            max_abs_weight: 0.0,
            max_weight_inv_sqrt_det: 0.0,
            start,
            end,
            children: None,
        };
        for &i in &self.order[start..end] {
            let b = &self.bounds[i as usize];
            for k in 0..d {
                node.lo[k] = node.lo[k].min(b.mean[k]);
                node.hi[k] = node.hi[k].max(b.mean[k]);
                node.max_half_width[k] = node.max_half_width[k].max(b.half_width[k]);
            }
            node.min_lambda_min = node.min_lambda_min.min(b.lambda_min);
            node.max_lambda_max = node.max_lambda_max.max(b.lambda_max);
            node.max_abs_weight = node.max_abs_weight.max(b.abs_weight);
            node.max_weight_inv_sqrt_det = node.max_weight_inv_sqrt_det.max(b.abs_weight * b.inv_sqrt_det);
        }
        let id = self.nodes.len();
        self.nodes.push(node);
        if end - start > LEAF_SIZE {
            let n = &self.nodes[id];
            let axis = (0..d).max_by(|&a, &b| (n.hi[a] - n.lo[a]).total_cmp(&(n.hi[b] - n.lo[b]))).unwrap_or(0);
            let mid = start + (end - start) / 2;
            let bounds = &self.bounds;
            self.order[start..end].select_nth_unstable_by(mid - start, |&a, &b| {
                bounds[a as usize].mean[axis].total_cmp(&bounds[b as usize].mean[axis]).then(a.cmp(&b))
            });
            let l = self.build_node(start, mid);
            let r = self.build_node(mid, end);
            self.nodes[id].children = Some((l, r));
        }
        id
    }

    /// Upper bound on `|w_i| |w_j| N(m_j; m_i, K_i + K_j)` over every `i` in the node, using
    /// `|K_i + K_j| ≥ max(|K_i|, |K_j|, (λ_min,i + λ_min,j)^d)` and
    /// `(m_j − m_i)ᵀ (K_i + K_j)⁻¹ (m_j − m_i) ≥ r² / (λ_max,i + λ_max,j)`.
    fn mass_bound(&self, node: &Node, q: &KeyBounds, dist2: f64) -> f64 {
        let d = self.dim as f64;
        let peak = node
            .max_weight_inv_sqrt_det
            .min(node.max_abs_weight * q.inv_sqrt_det)
            .min(node.max_abs_weight * (node.min_lambda_min + q.lambda_min).powf(-0.5 * d));
        let spread = node.max_lambda_max + q.lambda_max;
        q.abs_weight * peak * (-0.5 * d * LN_2PI - 0.5 * dist2 / spread).exp()
    }

    /// The left lobes that may survive the policy against right lobe `j`, ascending, and a bound
    /// on the total |mass| of the pairs skipped without evaluation.
    pub(crate) fn candidates(&self, right: &PairSide, j: usize) -> (Vec<u32>, f64) {
        let q = right.key_bounds(j);
        let mut out = Vec::new();
        let mut skipped = 0.0;
        if self.nodes.is_empty() {
            return (out, skipped);
        }
        let mut stack = vec![0usize];
        while let Some(id) = stack.pop() {
            let node = &self.nodes[id];
            let mut dist2 = 0.0;
            let mut sigma_separated = false;
            for k in 0..self.dim {
                let gap = (node.lo[k] - q.mean[k]).max(q.mean[k] - node.hi[k]).max(0.0);
                dist2 += gap * gap;
                if let Some(kk) = self.policy.sigma_k {
                    sigma_separated |= gap > kk * (node.max_half_width[k] + q.half_width[k]);
                }
            }
            let count = (node.end - node.start) as f64;
            let bound = self.mass_bound(node, &q, dist2);
            if sigma_separated || self.policy.mass_eps.is_some_and(|eps| bound <= eps) {
                skipped += bound * count;
                continue;
            }
            match node.children {
                Some((l, r)) => {
                    stack.push(r);
                    stack.push(l);
                }
                None => out.extend_from_slice(&self.order[node.start..node.end]),
            }
        }
        out.sort_unstable();
        (out, skipped)
    }
}
