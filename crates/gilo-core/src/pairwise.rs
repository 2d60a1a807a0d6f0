//! The one pairwise engine behind apply (§2), condition (§3), compose (§5), product (§1) and
//! partial product (§6).
//!
//! Every one of those closed forms pairs a left lobe `a` with a right lobe `b` through a shared
//! block of "key" coordinates. Each side contributes a key marginal `(m, K)`, the free
//! coordinates it keeps, `(μ_f, Σ_ff)`, and the cross-covariance `Σ_fk` between the two. With
//! `T = K_a + K_b` and `δ = m_b − m_a`, the pair gives
//!
//! ```text
//! mass = w_a w_b N(δ; 0, T)
//! B    = [Σ_fk(a); −Σ_fk(b)]
//! mean = [μ_f(a); μ_f(b)] + B T⁻¹ δ
//! cov  = diag(Σ_ff(a), Σ_ff(b)) − B T⁻¹ Bᵀ
//! ```
//!
//! Only `T` is factored (Cholesky), so near-δ key blocks (conditioning, spectral diagonals) never
//! need an inverse of their own. `docs/ARCHITECTURE.md` derives each operation from this form.

// Index loops over compile-time dims mirror the formulas and unroll predictably.
#![allow(clippy::needless_range_loop)]

use crate::cull::{CullIndex, CullPolicy, CullStats, KeyBounds};
use crate::error::{GiloError, Result};
use crate::linalg::{self, MAX_DIM};
use crate::mixture::{Mixture, broadcast_channels};
use rayon::prelude::*;

/// Evaluates `$body` with the constant `$D` equal to the run-time dimension `$n` (1..=8), so the
/// pair kernel is monomorphised for compile-time sizes; larger `$n` is a dimension error.
macro_rules! with_const_dim {
    ($n:expr, $D:ident => $body:expr) => {
        match $n {
            1 => {
                const $D: usize = 1;
                $body
            }
            2 => {
                const $D: usize = 2;
                $body
            }
            3 => {
                const $D: usize = 3;
                $body
            }
            4 => {
                const $D: usize = 4;
                $body
            }
            5 => {
                const $D: usize = 5;
                $body
            }
            6 => {
                const $D: usize = 6;
                $body
            }
            7 => {
                const $D: usize = 7;
                $body
            }
            8 => {
                const $D: usize = 8;
                $body
            }
            n => Err(GiloError::Dimension(format!("dimension {n} exceeds {MAX_DIM}"))),
        }
    };
}

/// One operand of a pairwise operation, split into key and free coordinates (struct-of-arrays).
#[derive(Debug, Clone)]
pub(crate) struct PairSide {
    pub(crate) len: usize,
    pub(crate) channels: usize,
    pub(crate) free_dim: usize,
    pub(crate) key_dim: usize,
    pub(crate) weights: Vec<f64>,
    pub(crate) free_mean: Vec<f64>,
    pub(crate) free_cov: Vec<f64>,
    pub(crate) cross: Vec<f64>,
    pub(crate) key_mean: Vec<f64>,
    pub(crate) key_cov: Vec<f64>,
}

impl PairSide {
    /// Splits every lobe of `m` into the `free` and `key` coordinate lists (which may overlap).
    pub(crate) fn from_mixture(m: &Mixture, free: &[usize], key: &[usize]) -> Self {
        let (n, d) = (m.len(), m.dim());
        let (df, dk) = (free.len(), key.len());
        let mut side = Self {
            len: n,
            channels: m.channels(),
            free_dim: df,
            key_dim: dk,
            weights: m.weights().to_vec(),
            free_mean: Vec::with_capacity(n * df),
            free_cov: Vec::with_capacity(n * df * df),
            cross: Vec::with_capacity(n * df * dk),
            key_mean: Vec::with_capacity(n * dk),
            key_cov: Vec::with_capacity(n * dk * dk),
        };
        for lobe in m.lobes() {
            let c = |r: usize, s: usize| lobe.cov[r * d + s];
            side.free_mean.extend(free.iter().map(|&r| lobe.mean[r]));
            side.key_mean.extend(key.iter().map(|&r| lobe.mean[r]));
            for &r in free {
                side.free_cov.extend(free.iter().map(|&s| c(r, s)));
                side.cross.extend(key.iter().map(|&s| c(r, s)));
            }
            for &r in key {
                side.key_cov.extend(key.iter().map(|&s| c(r, s)));
            }
        }
        side
    }

    /// A unit-weight point mass `δ(y − point)`: the `S → 0` limit used by conditioning (§3).
    pub(crate) fn point(point: &[f64]) -> Self {
        let dk = point.len();
        Self {
            len: 1,
            channels: 1,
            free_dim: 0,
            key_dim: dk,
            weights: vec![1.0],
            free_mean: Vec::new(),
            free_cov: Vec::new(),
            cross: Vec::new(),
            key_mean: point.to_vec(),
            key_cov: vec![0.0; dk * dk],
        }
    }

    fn key_cov(&self, i: usize) -> &[f64] {
        let k = self.key_dim;
        &self.key_cov[i * k * k..(i + 1) * k * k]
    }

    fn key_mean(&self, i: usize) -> &[f64] {
        &self.key_mean[i * self.key_dim..(i + 1) * self.key_dim]
    }

    pub(crate) fn weight(&self, i: usize) -> &[f64] {
        &self.weights[i * self.channels..(i + 1) * self.channels]
    }

    /// Conservative per-lobe bounds of the key marginal, for the culling index.
    pub(crate) fn key_bounds(&self, i: usize) -> KeyBounds {
        KeyBounds::new(self.key_mean(i), self.key_cov(i), self.weight(i))
    }
}

/// The Cholesky factor of `T`, the whitened residual `u = L⁻¹ δ` and `N(δ; 0, T)` of a pair.
struct PairMass<const DY: usize> {
    chol: [[f64; DY]; DY],
    whitened: [f64; DY],
    density: f64,
}

/// Factors `T = K_a + K_b` and evaluates `ln N(m_b; m_a, T)` (MATH.md §8, in log space).
#[inline(always)]
fn pair_mass<const DY: usize>(a: &PairSide, i: usize, b: &PairSide, j: usize) -> Option<PairMass<DY>> {
    let (ka, kb) = (a.key_cov(i), b.key_cov(j));
    let mut chol = [[0.0; DY]; DY];
    for (r, row) in chol.iter_mut().enumerate() {
        for (s, v) in row.iter_mut().enumerate().take(r + 1) {
            *v = ka[r * DY + s] + kb[r * DY + s];
        }
    }
    let flat = chol.as_flattened_mut();
    if !linalg::cholesky_in_place(flat, DY) {
        return None;
    }
    let (ma, mb) = (a.key_mean(i), b.key_mean(j));
    let mut whitened = [0.0; DY];
    for k in 0..DY {
        whitened[k] = mb[k] - ma[k];
    }
    linalg::forward_solve_in_place(flat, DY, &mut whitened);
    // N = exp(−½(‖u‖² + d ln 2π)) / Π L_ii. The product stays in the normal range for any scale
    // the design supports; outside it, fall back to the log-space form of MATH.md §8.
    let mut diag = 1.0;
    for k in 0..DY {
        diag *= flat[k * DY + k];
    }
    let exponent = -0.5 * (linalg::norm_squared(&whitened) + DY as f64 * linalg::LN_2PI);
    let density = if diag.is_normal() && diag < 1e280 {
        exponent.exp() / diag
    } else {
        linalg::log_normal_from_whitened(flat, DY, &whitened).exp()
    };
    Some(PairMass { chol, whitened, density })
}

/// The error for a pair whose `T = K_a + K_b` fails its Cholesky factorisation.
fn key_sum_not_spd(i: usize) -> GiloError {
    GiloError::NotSpd { index: i, why: "sum of key covariances is not positive definite".into() }
}

/// Writes the pair's output mean (`DO` values) and covariance (`DO×DO`) by the update in the
/// module docs.
#[inline(always)]
fn pair_lobe<const DO: usize, const DY: usize>(
    pm: &PairMass<DY>,
    a: &PairSide,
    i: usize,
    b: &PairSide,
    j: usize,
    mean: &mut [f64; DO],
    cov: &mut [[f64; DO]; DO],
) {
    let (fa, fb) = (a.free_dim, b.free_dim);
    let mut w = [[0.0; DY]; DO];
    let cross_a = &a.cross[i * fa * DY..(i + 1) * fa * DY];
    let cross_b = &b.cross[j * fb * DY..(j + 1) * fb * DY];
    for r in 0..DO {
        for k in 0..DY {
            w[r][k] = if r < fa { cross_a[r * DY + k] } else { -cross_b[(r - fa) * DY + k] };
        }
        linalg::forward_solve_in_place(pm.chol.as_flattened(), DY, &mut w[r]);
    }
    *cov = [[0.0; DO]; DO];
    let cov_a = &a.free_cov[i * fa * fa..(i + 1) * fa * fa];
    let cov_b = &b.free_cov[j * fb * fb..(j + 1) * fb * fb];
    for r in 0..DO {
        let base = if r < fa { a.free_mean[i * fa + r] } else { b.free_mean[j * fb + r - fa] };
        let mut s = base;
        for k in 0..DY {
            s += w[r][k] * pm.whitened[k];
        }
        mean[r] = s;
        for c in 0..=r {
            let base = match (r < fa, c < fa) {
                (true, true) => cov_a[r * fa + c],
                (false, false) => cov_b[(r - fa) * fb + (c - fa)],
                _ => 0.0,
            };
            let mut s = base;
            for k in 0..DY {
                s -= w[r][k] * w[c][k];
            }
            cov[r][c] = s;
            cov[c][r] = s;
        }
    }
}

/// A piece of work: right lobe `j` against the left candidates `cands[range]`.
struct WorkItem {
    j: usize,
    slot: usize,
    range: std::ops::Range<usize>,
}

/// What one work item contributed: lobes kept (written at the start of its slices), pairs
/// evaluated and the exact |mass| it dropped.
struct ItemOut {
    kept: usize,
    evaluated: u64,
    dropped_exact: Vec<f64>,
}

/// Mutable output slices of one work item: weights, means and covariances.
struct ItemSlices<'a> {
    weights: &'a mut [f64],
    means: &'a mut [f64],
    covs: &'a mut [f64],
}

/// Which left lobes to try for one right lobe.
enum Candidates {
    All,
    List(Vec<u32>),
}

/// Tuning of the streaming driver.
#[derive(Debug, Clone, Copy)]
pub(crate) struct StreamConfig {
    /// Flush to the sink once this many output lobes are buffered.
    pub(crate) chunk_lobes: usize,
}

impl Default for StreamConfig {
    fn default() -> Self {
        Self { chunk_lobes: 1 << 20 }
    }
}

/// Largest number of pairs in one parallel work item.
const ITEM_PAIRS: usize = 4096;

/// Pairs every right lobe with the left lobes the policy keeps, streaming the output lobes
/// (ordered by right index, then left index) to `sink` in chunks. Output lobes are over
/// `[left free; right free]`; `template` fixes their dim, out_dim and channels.
pub(crate) fn pairwise_stream(
    left: &PairSide,
    right: &PairSide,
    policy: &CullPolicy,
    template: &Mixture,
    config: StreamConfig,
    sink: &mut dyn FnMut(Mixture) -> Result<()>,
) -> Result<CullStats> {
    policy.check()?;
    let channels = broadcast_channels(left.channels, right.channels)?;
    let out_dim = left.free_dim + right.free_dim;
    let dy = left.key_dim;
    if dy != right.key_dim || template.dim() != out_dim || template.channels() != channels {
        return Err(GiloError::Dimension(format!(
            "internal pairing mismatch: key dims {} vs {}, output dim {out_dim} vs {}",
            left.key_dim,
            right.key_dim,
            template.dim()
        )));
    }
    if !(1..=MAX_DIM).contains(&out_dim) || !(1..=MAX_DIM).contains(&dy) {
        return Err(GiloError::Dimension(format!(
            "result would have dim {out_dim} over {dy} shared coordinates; both must be in 1..={MAX_DIM}"
        )));
    }
    let index = policy.is_active().then(|| CullIndex::build(left, policy));
    let mut stats = CullStats::new(channels, left.len as u64 * right.len as u64);
    // Bound the memory of candidate lists: about 4M candidates per block of right lobes.
    let block = (4usize << 20).div_ceil(left.len.max(1)).clamp(1, 4096);
    let mut j0 = 0;
    while j0 < right.len {
        let js = j0..(j0 + block).min(right.len);
        j0 = js.end;
        let cands: Vec<(Candidates, f64)> = js
            .clone()
            .into_par_iter()
            .map(|j| match &index {
                Some(ix) => {
                    let (list, skipped_bound) = ix.candidates(right, j);
                    (Candidates::List(list), skipped_bound)
                }
                None => (Candidates::All, 0.0),
            })
            .collect();
        let mut items = Vec::new();
        for (slot, (j, (c, skipped_bound))) in js.zip(&cands).enumerate() {
            stats.add_skipped_bound(*skipped_bound);
            let n = match c {
                Candidates::All => left.len,
                Candidates::List(l) => l.len(),
            };
            let mut s = 0;
            while s < n {
                let e = (s + ITEM_PAIRS).min(n);
                items.push(WorkItem { j, slot, range: s..e });
                s = e;
            }
        }
        let mut start = 0;
        while start < items.len() {
            // Group items so one group yields at most `chunk_lobes` lobes.
            let mut end = start;
            let mut pairs: usize = 0;
            while end < items.len()
                && (end == start || pairs.saturating_add(items[end].range.len()) <= config.chunk_lobes)
            {
                pairs += items[end].range.len();
                end += 1;
            }
            let group = &items[start..end];
            let (c, d) = (channels, out_dim);
            let (mut w, mut m, mut cv) = (vec![0.0; pairs * c], vec![0.0; pairs * d], vec![0.0; pairs * d * d]);
            let mut slices = Vec::with_capacity(group.len());
            let (mut rw, mut rm, mut rc) = (&mut w[..], &mut m[..], &mut cv[..]);
            for item in group {
                let n = item.range.len();
                let (a, b) = std::mem::take(&mut rw).split_at_mut(n * c);
                let (e, f) = std::mem::take(&mut rm).split_at_mut(n * d);
                let (g, h) = std::mem::take(&mut rc).split_at_mut(n * d * d);
                slices.push(ItemSlices { weights: a, means: e, covs: g });
                (rw, rm, rc) = (b, f, h);
            }
            let outs: Vec<ItemOut> = group
                .par_iter()
                .zip(slices)
                .map(|(item, out)| {
                    let cand: &[u32] = match &cands[item.slot].0 {
                        Candidates::All => &[],
                        Candidates::List(l) => l,
                    };
                    run_item(left, right, item, cand, policy, out, out_dim, dy)
                })
                .collect::<Result<_>>()?;
            // Compact the kept lobes of each item to the front, in item order.
            let (mut src, mut dst) = (0, 0);
            for (item, o) in group.iter().zip(&outs) {
                stats.add_item(o.evaluated, o.kept as u64, &o.dropped_exact);
                if src != dst {
                    w.copy_within(src * c..(src + o.kept) * c, dst * c);
                    m.copy_within(src * d..(src + o.kept) * d, dst * d);
                    cv.copy_within(src * d * d..(src + o.kept) * d * d, dst * d * d);
                }
                src += item.range.len();
                dst += o.kept;
            }
            w.truncate(dst * c);
            m.truncate(dst * d);
            cv.truncate(dst * d * d);
            if dst > 0 {
                sink(template.with_storage(w, m, cv))?;
            }
            start = end;
        }
    }
    Ok(stats)
}

/// Evaluates one work item, dispatching to the pair kernel for its compile-time dims.
#[allow(clippy::too_many_arguments)]
fn run_item(
    left: &PairSide,
    right: &PairSide,
    item: &WorkItem,
    cand: &[u32],
    policy: &CullPolicy,
    out: ItemSlices<'_>,
    out_dim: usize,
    dy: usize,
) -> Result<ItemOut> {
    with_const_dim!(out_dim, DO => with_const_dim!(dy, DY => run_item_dims::<DO, DY>(left, right, item, cand, policy, out)))
}

fn run_item_dims<const DO: usize, const DY: usize>(
    left: &PairSide,
    right: &PairSide,
    item: &WorkItem,
    cand: &[u32],
    policy: &CullPolicy,
    out: ItemSlices<'_>,
) -> Result<ItemOut> {
    let j = item.j;
    let channels = out.weights.len() / item.range.len().max(1);
    let mut kept = 0;
    let mut dropped_exact = vec![0.0; channels];
    let mut weight = [0.0; MAX_DIM];
    let weight = &mut weight[..channels];
    let wr = right.weight(j);
    let sigma_box = policy.sigma_k.map(|k| (k, right.key_bounds(j)));
    let (mut mean, mut cov) = ([0.0; DO], [[0.0; DO]; DO]);
    for pos in item.range.clone() {
        let i = if cand.is_empty() { pos } else { cand[pos] as usize };
        if let Some((k, rb)) = &sigma_box
            && !left.key_bounds(i).sigma_boxes_overlap(rb, *k)
        {
            let m = pair_mass::<DY>(left, i, right, j).map_or(0.0, |p| p.density);
            add_weighted(&mut dropped_exact, left.weight(i), wr, m, true);
            continue;
        }
        let pm = pair_mass::<DY>(left, i, right, j).ok_or_else(|| key_sum_not_spd(i))?;
        let density = pm.density;
        weight.fill(0.0);
        add_weighted(weight, left.weight(i), wr, density, false);
        let peak = weight.iter().fold(0.0f64, |m, w| m.max(w.abs()));
        if policy.mass_eps.is_some_and(|eps| peak <= eps) {
            add_weighted(&mut dropped_exact, left.weight(i), wr, density, true);
            continue;
        }
        pair_lobe::<DO, DY>(&pm, left, i, right, j, &mut mean, &mut cov);
        out.weights[kept * channels..(kept + 1) * channels].copy_from_slice(weight);
        out.means[kept * DO..(kept + 1) * DO].copy_from_slice(&mean);
        out.covs[kept * DO * DO..(kept + 1) * DO * DO].copy_from_slice(cov.as_flattened());
        kept += 1;
    }
    Ok(ItemOut { kept, evaluated: item.range.len() as u64, dropped_exact })
}

/// `acc_c += (|)w_a,c · w_b,c · density(|)` with 1-channel broadcast.
#[inline(always)]
fn add_weighted(acc: &mut [f64], wa: &[f64], wb: &[f64], density: f64, absolute: bool) {
    for (c, a) in acc.iter_mut().enumerate() {
        let v = wa[if wa.len() == 1 { 0 } else { c }] * wb[if wb.len() == 1 { 0 } else { c }] * density;
        *a += if absolute { v.abs() } else { v };
    }
}

/// Calls `visit(i, N(δ; 0, T))` for every left lobe `i` against right lobe `j`, in order: the
/// mass-only half of the pair formula (module docs), shared by every pass that needs no lobes.
#[inline(always)]
fn right_lobe_densities<const DY: usize>(
    left: &PairSide,
    right: &PairSide,
    j: usize,
    mut visit: impl FnMut(usize, f64),
) -> Result<()> {
    for i in 0..left.len {
        let pm = pair_mass::<DY>(left, i, right, j).ok_or_else(|| key_sum_not_spd(i))?;
        visit(i, pm.density);
    }
    Ok(())
}

/// `Σ_ij w_i w_j N(m_j; m_i, K_i + K_j)` over all pairs: the total mass of the pairing, which
/// is the inner product `∫ A·B` when the key is every coordinate.
pub(crate) fn pairwise_total_mass(left: &PairSide, right: &PairSide) -> Result<Vec<f64>> {
    let channels = broadcast_channels(left.channels, right.channels)?;
    let dy = left.key_dim;
    let parts = with_const_dim!(dy, DY => (0..right.len)
        .into_par_iter()
        .map(|j| {
            let mut acc = vec![0.0; channels];
            right_lobe_densities::<DY>(left, right, j, |i, density| {
                add_weighted(&mut acc, left.weight(i), right.weight(j), density, false)
            })?;
            Ok(acc)
        })
        .collect::<Result<Vec<_>>>())?;
    // Sum in a fixed order so the result has the same bits on every run.
    let mut total = vec![0.0; channels];
    for p in parts {
        for (t, v) in total.iter_mut().zip(p) {
            *t += v;
        }
    }
    Ok(total)
}

/// One sequential pass over every pair's mass `U_ij = w_i w_j N(m_j; m_i, K_i + K_j)` (per
/// channel, MATH.md §2) without building any output lobe: `visit(i, j, U_ij)`, ordered by right
/// index, then left index, as [`pairwise_stream`] orders its lobes. Sequential, so that a
/// consumer drawing random numbers (stochastic summation) is deterministic.
pub(crate) fn pairwise_masses(
    left: &PairSide,
    right: &PairSide,
    mut visit: impl FnMut(usize, usize, &[f64]),
) -> Result<()> {
    let channels = broadcast_channels(left.channels, right.channels)?;
    let mut mass = vec![0.0; channels];
    with_const_dim!(left.key_dim, DY => (0..right.len).try_for_each(|j| {
        right_lobe_densities::<DY>(left, right, j, |i, density| {
            mass.fill(0.0);
            add_weighted(&mut mass, left.weight(i), right.weight(j), density, false);
            visit(i, j, &mass);
        })
    }))
}

/// The exact output lobes (weight = pair mass, mean and covariance by the module-docs update) of
/// the listed pairs `(left i, right j)`, in the listed order, with `template`'s shape: the lobes
/// [`pairwise_stream`] would emit for those pairs, without touching the others.
pub(crate) fn pairwise_lobes(
    left: &PairSide,
    right: &PairSide,
    pairs: &[(usize, usize)],
    template: &Mixture,
) -> Result<Mixture> {
    let channels = broadcast_channels(left.channels, right.channels)?;
    let (d, dy) = (left.free_dim + right.free_dim, left.key_dim);
    if dy != right.key_dim || template.dim() != d || template.channels() != channels {
        return Err(GiloError::Dimension(format!(
            "internal pairing mismatch: key dims {dy} vs {}, output dim {d} vs {}",
            right.key_dim,
            template.dim()
        )));
    }
    let n = pairs.len();
    let (mut w, mut m, mut cv) = (vec![0.0; n * channels], vec![0.0; n * d], vec![0.0; n * d * d]);
    with_const_dim!(d, DO => with_const_dim!(dy, DY => {
        let (mut mean, mut cov) = ([0.0; DO], [[0.0; DO]; DO]);
        for (k, &(i, j)) in pairs.iter().enumerate() {
            let pm = pair_mass::<DY>(left, i, right, j).ok_or_else(|| key_sum_not_spd(i))?;
            add_weighted(&mut w[k * channels..(k + 1) * channels], left.weight(i), right.weight(j), pm.density, false);
            pair_lobe::<DO, DY>(&pm, left, i, right, j, &mut mean, &mut cov);
            m[k * DO..(k + 1) * DO].copy_from_slice(&mean);
            cv[k * DO * DO..(k + 1) * DO * DO].copy_from_slice(cov.as_flattened());
        }
        Ok(())
    }))?;
    Ok(template.with_storage(w, m, cv))
}
