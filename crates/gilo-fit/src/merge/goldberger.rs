//! Goldberger & Roweis (2005), "Hierarchical clustering of a mixture model": alternate
//! (1) assigning each component `f_i` to the reduced component `g_j` of the same sign that
//! minimises `KL(f_i ‖ g_j)` and (2) refitting each `g_j` by moment matching its members, which
//! minimises `Σ_{i→j} a_i KL(f_i ‖ g_j)`. Neither step increases the objective
//! `J = Σ_i a_i KL(f_i ‖ g_π(i))`.
//!
//! The paper scores every (component, cluster) pair, O(N·M) per iteration; with
//! `candidates = Some(k)` a component only scores its current cluster and the `k` clusters whose
//! means are nearest (k-d tree, means over the typical lobe width), `O(N k log M)`. Both variants
//! keep the monotone objective, since the current cluster is always a candidate.

use super::kdtree::KdTree;
use super::lobes::LobeSet;
use super::{GoldbergerOptions, GrInit, Reduction, Target, runnalls};
use gilo_core::synthetic::Rng;
use gilo_core::{GiloError, Mixture, Result};
use rayon::prelude::*;

/// See [`super::reduce_goldberger`].
pub(crate) fn reduce(m: &Mixture, target: usize, opts: &GoldbergerOptions) -> Result<Reduction> {
    if target == 0 && !m.is_empty() {
        return Err(GiloError::InvalidArgument("target count must be at least 1".into()));
    }
    if opts.candidates == Some(0) {
        return Err(GiloError::InvalidArgument("Goldberger–Roweis needs at least 1 candidate cluster".into()));
    }
    let components = LobeSet::from_mixture(m)?;
    let scales = components.axis_scales();
    let mut assignment = initial_assignment(m, &components, &scales, target, &opts.init)?;
    let mut history = Vec::new();
    let mut clusters;
    let mut iteration = 0;
    loop {
        clusters = refit(&components, &mut assignment)?;
        let j = objective(&components, &clusters, &assignment);
        history.push(j);
        let stalled = history.len() >= 2 && history[history.len() - 2] - j <= opts.tol * j.abs();
        if iteration == opts.max_iters || stalled {
            break;
        }
        let changed = assign(&components, &clusters, &scales, opts.candidates, &mut assignment);
        iteration += 1;
        tracing::debug!(iteration, objective = j, changed, "goldberger-roweis");
        if changed == 0 {
            break;
        }
    }
    let mixture = clusters.to_mixture(m, &(0..clusters.len()).collect::<Vec<_>>())?;
    tracing::debug!(from = m.len(), to = mixture.len(), iterations = iteration, "goldberger-roweis reduction");
    Ok(Reduction { mixture, assignment, merge_costs: Vec::new(), objective_history: history })
}

/// The starting clusters as an assignment of components.
fn initial_assignment(
    m: &Mixture,
    components: &LobeSet,
    scales: &[f64],
    target: usize,
    init: &GrInit,
) -> Result<Vec<usize>> {
    match init {
        GrInit::Runnalls(opts) => Ok(runnalls::reduce(m, Target::Count(target), opts)?.assignment),
        GrInit::KMeansPlusPlus { seed } => Ok(kmeans_pp(components, scales, target, *seed)),
    }
}

/// k-means++ seeding (Arthur & Vassilvitskii 2007) on the scaled means, per sign, with
/// probability `∝ a_i D(i)²`; each sign class gets seeds in proportion to its size (at least
/// one), and each component starts in the cluster of its nearest same-sign seed. O(N·M).
fn kmeans_pp(set: &LobeSet, scales: &[f64], target: usize, seed: u64) -> Vec<usize> {
    let n = set.len();
    let pts = set.scaled_means(scales);
    let d = set.dim;
    let dist2 = |i: usize, j: usize| (0..d).map(|a| (pts[i * d + a] - pts[j * d + a]).powi(2)).sum::<f64>();
    let mut rng = Rng::new(seed);
    let mut assignment = vec![0; n];
    let mut next_cluster = 0;
    let mut remaining = target.min(n);
    let positives = set.positive.iter().filter(|p| **p).count();
    for sign in [true, false] {
        let class: Vec<usize> = (0..n).filter(|i| set.positive[*i] == sign).collect();
        if class.is_empty() {
            continue;
        }
        let share = if sign && positives < n { (remaining * class.len()).div_ceil(n) } else { remaining };
        // Leave at least one seed for the negative class when it exists.
        let reserve = usize::from(sign && positives < n);
        let quota = share.min(remaining.saturating_sub(reserve)).clamp(1, class.len());
        remaining = remaining.saturating_sub(quota);
        let mut best = vec![f64::INFINITY; class.len()];
        for s in 0..quota {
            let score: Vec<f64> = class
                .iter()
                .zip(&best)
                .map(|(i, b)| if s == 0 { set.mass[*i].max(1e-300) } else { set.mass[*i] * b })
                .collect();
            let pick = sample(&mut rng, &score).unwrap_or(s.min(class.len() - 1));
            let seed_index = class[pick];
            for (k, i) in class.iter().enumerate() {
                let dd = dist2(*i, seed_index);
                if dd < best[k] || s == 0 {
                    best[k] = dd;
                    assignment[*i] = next_cluster + s;
                }
            }
        }
        next_cluster += quota;
    }
    assignment
}

/// An index drawn with probability proportional to `score` (`None` when all are zero).
fn sample(rng: &mut Rng, score: &[f64]) -> Option<usize> {
    let total: f64 = score.iter().sum();
    if !(total > 0.0 && total.is_finite()) {
        return None;
    }
    let mut u = rng.uniform(0.0, total);
    for (i, s) in score.iter().enumerate() {
        if u < *s {
            return Some(i);
        }
        u -= s;
    }
    score.iter().rposition(|s| *s > 0.0)
}

/// Moment-matches each cluster's members; drops empty clusters, relabelling `assignment`.
fn refit(components: &LobeSet, assignment: &mut [usize]) -> Result<LobeSet> {
    let n_clusters = assignment.iter().max().map_or(0, |m| m + 1);
    let mut members = vec![Vec::new(); n_clusters];
    for (i, c) in assignment.iter().enumerate() {
        members[*c].push(i);
    }
    let mut relabel = vec![usize::MAX; n_clusters];
    let mut clusters = LobeSet::new(components.dim, components.channels);
    for (c, group) in members.iter().enumerate().filter(|(_, g)| !g.is_empty()) {
        let (mut w, mut mu, mut cov) =
            (vec![0.0; components.channels], vec![0.0; components.dim], vec![0.0; components.dim * components.dim]);
        components.merged_into(group, &mut w, &mut mu, &mut cov);
        relabel[c] = clusters.push(&w, &mu, &cov)?;
    }
    for c in assignment.iter_mut() {
        *c = relabel[*c];
    }
    Ok(clusters)
}

/// `J = Σ_i a_i KL(f_i ‖ g_π(i))`.
fn objective(components: &LobeSet, clusters: &LobeSet, assignment: &[usize]) -> f64 {
    assignment.iter().enumerate().map(|(i, c)| components.mass[i] * components.kl_to(i, clusters, *c)).sum()
}

/// Moves each component to its best same-sign candidate cluster; returns how many moved.
fn assign(
    components: &LobeSet,
    clusters: &LobeSet,
    scales: &[f64],
    candidates: Option<usize>,
    assignment: &mut [usize],
) -> usize {
    let tree = candidates
        .map(|_| KdTree::build(clusters.dim, clusters.scaled_means(scales), (0..clusters.len() as u32).collect()));
    let comp_pts = components.scaled_means(scales);
    let d = components.dim;
    let choices: Vec<usize> = assignment
        .par_iter()
        .enumerate()
        .map(|(i, &current)| {
            let sign = components.positive[i];
            let same_sign = |j: u32| clusters.positive[j as usize] == sign;
            let pool: Vec<u32> = match (&tree, candidates) {
                (Some(t), Some(k)) => t.knn(&comp_pts[i * d..(i + 1) * d], k, same_sign),
                _ => (0..clusters.len() as u32).filter(|j| same_sign(*j)).collect(),
            };
            let mut best = (components.kl_to(i, clusters, current), current);
            for j in pool.into_iter().map(|j| j as usize).filter(|j| *j != current) {
                let kl = components.kl_to(i, clusters, j);
                if kl < best.0 {
                    best = (kl, j);
                }
            }
            best.1
        })
        .collect();
    let changed = choices.iter().zip(assignment.iter()).filter(|(a, b)| a != b).count();
    assignment.copy_from_slice(&choices);
    changed
}
