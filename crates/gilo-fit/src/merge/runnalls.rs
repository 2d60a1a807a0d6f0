//! Runnalls' (2007) greedy reduction over k-nearest-neighbour candidate pairs.
//!
//! Each live lobe keeps candidates: its `k` nearest same-sign live neighbours (k-d tree over
//! means divided by the typical lobe width per axis). A binary min-heap holds the candidate pairs
//! keyed by their cost, with lazy invalidation: a popped entry whose first lobe is dead is
//! dropped; one whose partner has been merged away is re-aimed at the lobe that partner ended in
//! (its merged descendant, at most one new cost), so no lobe runs out of partners. A merged lobe
//! is inserted into the tree and its `k` neighbours are searched afresh. The tree is rebuilt over
//! the live lobes whenever dead ones outnumber them. Every pop pushes at most one entry, so the
//! heap never outgrows its `O(N k)` start: time `O(N k log N)`, memory `O(N k)`.

use super::kdtree::KdTree;
use super::lobes::LobeSet;
use super::{Reduction, RunnallsOptions, Target};
use gilo_core::{GiloError, Mixture, Result};
use rayon::prelude::*;
use std::cmp::{Ordering, Reverse};
use std::collections::BinaryHeap;

/// A candidate merge of lobe `a` with lobe `b` at Runnalls cost `cost`.
#[derive(Clone, Copy, PartialEq)]
struct Entry {
    cost: f64,
    a: u32,
    b: u32,
}

impl Eq for Entry {}

impl Ord for Entry {
    fn cmp(&self, other: &Self) -> Ordering {
        self.cost.total_cmp(&other.cost).then(self.a.cmp(&other.a)).then(self.b.cmp(&other.b))
    }
}

impl PartialOrd for Entry {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

/// The state of one greedy reduction.
struct Greedy {
    set: LobeSet,
    scales: Vec<f64>,
    tree: KdTree,
    alive: Vec<bool>,
    /// For a merged-away lobe, the lobe it was merged into.
    merged_into: Vec<u32>,
    heap: BinaryHeap<Reverse<Entry>>,
    k: usize,
    live: usize,
    dead_in_tree: usize,
}

impl Greedy {
    fn new(set: LobeSet, k: usize) -> Self {
        let n = set.len();
        let scales = set.axis_scales();
        let tree = KdTree::build(set.dim, set.scaled_means(&scales), (0..n as u32).collect());
        let mut g = Self {
            set,
            scales,
            tree,
            alive: vec![true; n],
            merged_into: vec![u32::MAX; n],
            heap: BinaryHeap::new(),
            k,
            live: n,
            dead_in_tree: 0,
        };
        // Each symmetric pair once: (i, j) is kept by i when i < j or when j does not list i.
        let lists: Vec<Vec<u32>> = (0..n).into_par_iter().map(|i| g.neighbours(i as u32)).collect();
        let entries: Vec<Vec<Entry>> = (0..n)
            .into_par_iter()
            .map(|i| {
                let a = i as u32;
                let own = lists[i].iter().filter(|&&b| a < b || !lists[b as usize].contains(&a));
                own.map(|&b| g.entry(a, b)).collect()
            })
            .collect();
        g.heap = entries.into_iter().flatten().map(Reverse).collect();
        g
    }

    /// The `k` nearest live same-sign lobes of `a`.
    fn neighbours(&self, a: u32) -> Vec<u32> {
        let (alive, positive) = (&self.alive, &self.set.positive);
        let sign = positive[a as usize];
        let accept = |j: u32| j != a && alive[j as usize] && positive[j as usize] == sign;
        self.tree.knn(self.tree.coords_of(a), self.k, accept)
    }

    fn entry(&self, a: u32, b: u32) -> Entry {
        Entry { cost: self.set.pair_cost(a as usize, b as usize), a, b }
    }

    /// The cheapest valid candidate; stale entries of live lobes are re-aimed (module docs).
    fn pop_valid(&mut self) -> Option<Entry> {
        while let Some(Reverse(e)) = self.heap.pop() {
            let (a, b) = (e.a as usize, e.b as usize);
            if !self.alive[a] {
                continue;
            }
            if self.alive[b] {
                return Some(e);
            }
            let r = self.representative(b);
            if r != a {
                self.heap.push(Reverse(self.entry(e.a, r as u32)));
            }
        }
        None
    }

    /// Merges `a` and `b` into a new lobe and gives it candidates.
    fn merge(&mut self, a: u32, b: u32) -> Result<()> {
        let id = self.set.push_merged(&[a as usize, b as usize])?;
        let coords: Vec<f64> = self.set.mean_of(id).iter().zip(&self.scales).map(|(v, s)| v / s).collect();
        let tree_id = self.tree.insert(&coords);
        debug_assert_eq!(tree_id as usize, id);
        for x in [a, b] {
            self.alive[x as usize] = false;
            self.merged_into[x as usize] = id as u32;
        }
        self.alive.push(true);
        self.merged_into.push(u32::MAX);
        self.live -= 1;
        self.dead_in_tree += 2;
        if self.dead_in_tree > self.live {
            let ids = (0..self.alive.len() as u32).filter(|i| self.alive[*i as usize]).collect();
            self.tree.rebuild(ids);
            self.dead_in_tree = 0;
            tracing::debug!(live = self.live, "runnalls: rebuilt the neighbour tree");
        }
        let list: Vec<Entry> = self.neighbours(id as u32).into_iter().map(|b| self.entry(id as u32, b)).collect();
        self.heap.extend(list.into_iter().map(Reverse));
        Ok(())
    }

    /// The live lobe that original lobe `i` ended in, with path compression.
    fn representative(&mut self, i: usize) -> usize {
        let mut r = i;
        while self.merged_into[r] != u32::MAX {
            r = self.merged_into[r] as usize;
        }
        let mut x = i;
        while self.merged_into[x] != u32::MAX {
            let next = self.merged_into[x] as usize;
            self.merged_into[x] = r as u32;
            x = next;
        }
        r
    }
}

/// See [`super::reduce_runnalls`].
pub(crate) fn reduce(m: &Mixture, target: Target, opts: &RunnallsOptions) -> Result<Reduction> {
    if opts.neighbours == 0 {
        return Err(GiloError::InvalidArgument("Runnalls needs at least 1 neighbour per lobe".into()));
    }
    let (count, max_cost) = match target {
        Target::Count(n) if n == 0 && !m.is_empty() => {
            return Err(GiloError::InvalidArgument("target count must be at least 1".into()));
        }
        Target::Count(n) => (n, f64::INFINITY),
        Target::MaxCost(c) if c.is_nan() || c < 0.0 => {
            return Err(GiloError::InvalidArgument(format!("cost threshold must be ≥ 0, got {c}")));
        }
        Target::MaxCost(c) => (1, c),
    };
    let set = LobeSet::from_mixture(m)?;
    let n = set.len();
    let mut g = Greedy::new(set, opts.neighbours);
    let mut costs = Vec::new();
    while g.live > count {
        let Some(e) = g.pop_valid() else { break };
        if e.cost > max_cost || e.cost.is_infinite() {
            break;
        }
        g.merge(e.a, e.b)?;
        costs.push(e.cost);
    }
    if g.live > count && matches!(target, Target::Count(_)) {
        tracing::warn!(live = g.live, count, "runnalls: no mergeable same-sign pair left before the target count");
    }
    let survivors: Vec<usize> = (0..g.alive.len()).filter(|i| g.alive[*i]).collect();
    let mut slot = vec![usize::MAX; g.alive.len()];
    for (k, s) in survivors.iter().enumerate() {
        slot[*s] = k;
    }
    let assignment = (0..n).map(|i| slot[g.representative(i)]).collect();
    let mixture = g.set.to_mixture(m, &survivors)?;
    tracing::debug!(from = n, to = survivors.len(), merges = costs.len(), "runnalls reduction");
    Ok(Reduction { mixture, assignment, merge_costs: costs, objective_history: Vec::new() })
}
