//! A k-d tree over points that are only ever added (removed points are filtered by the caller
//! and dropped at the next rebuild): median splits at build, inserts into the leaf that the split
//! planes route a point to. Plane-distance pruning stays exact for inserted points, because every
//! point lies on the side of each split plane that it was routed to.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

const LEAF_SIZE: usize = 16;

enum Node {
    Split { axis: usize, value: f64, left: usize, right: usize },
    Leaf(Vec<u32>),
}

/// The tree over `dim`-d points indexed by id (`coords[id·dim..]`).
pub(crate) struct KdTree {
    dim: usize,
    coords: Vec<f64>,
    nodes: Vec<Node>,
}

/// A candidate at squared distance `d2`, ordered by `(d2, id)` so results are deterministic.
#[derive(Clone, Copy, PartialEq)]
struct Candidate {
    d2: f64,
    id: u32,
}

impl Eq for Candidate {}

impl Ord for Candidate {
    fn cmp(&self, other: &Self) -> Ordering {
        self.d2.total_cmp(&other.d2).then(self.id.cmp(&other.id))
    }
}

impl PartialOrd for Candidate {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl KdTree {
    /// A tree over the points `ids` of `coords` (all ids must index `coords`).
    pub(crate) fn build(dim: usize, coords: Vec<f64>, ids: Vec<u32>) -> Self {
        let mut tree = Self { dim, coords, nodes: Vec::new() };
        tree.build_node(ids);
        tree
    }

    /// Rebuilds over a subset of the stored points (the rest stay stored but are not indexed).
    pub(crate) fn rebuild(&mut self, ids: Vec<u32>) {
        self.nodes.clear();
        self.build_node(ids);
    }

    fn point(&self, id: u32) -> &[f64] {
        let i = id as usize * self.dim;
        &self.coords[i..i + self.dim]
    }

    fn build_node(&mut self, mut ids: Vec<u32>) -> usize {
        let index = self.nodes.len();
        if ids.len() <= LEAF_SIZE {
            self.nodes.push(Node::Leaf(ids));
            return index;
        }
        let axis = self.widest_axis(&ids);
        let mid = ids.len() / 2;
        ids.select_nth_unstable_by(mid, |a, b| self.point(*a)[axis].total_cmp(&self.point(*b)[axis]).then(a.cmp(b)));
        let value = self.point(ids[mid])[axis];
        let right_ids = ids.split_off(mid);
        self.nodes.push(Node::Leaf(Vec::new()));
        let left = self.build_node(ids);
        let right = self.build_node(right_ids);
        self.nodes[index] = Node::Split { axis, value, left, right };
        index
    }

    /// The axis of largest extent among `ids`.
    fn widest_axis(&self, ids: &[u32]) -> usize {
        let extent = |a: usize| {
            let (lo, hi) = ids.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), id| {
                let v = self.point(*id)[a];
                (lo.min(v), hi.max(v))
            });
            hi - lo
        };
        (0..self.dim).max_by(|a, b| extent(*a).total_cmp(&extent(*b))).unwrap_or(0)
    }

    /// Stores point `coords` under the next id (which it returns) and indexes it.
    pub(crate) fn insert(&mut self, coords: &[f64]) -> u32 {
        let id = (self.coords.len() / self.dim) as u32;
        self.coords.extend_from_slice(coords);
        let mut node = 0;
        loop {
            match &mut self.nodes[node] {
                Node::Split { axis, value, left, right } => {
                    node = if coords[*axis] < *value { *left } else { *right };
                }
                Node::Leaf(items) => {
                    items.push(id);
                    return id;
                }
            }
        }
    }

    /// The coordinates stored for `id`.
    pub(crate) fn coords_of(&self, id: u32) -> &[f64] {
        self.point(id)
    }

    /// Up to `k` nearest indexed points to `query` that `accept` admits, nearest first.
    pub(crate) fn knn(&self, query: &[f64], k: usize, accept: impl Fn(u32) -> bool) -> Vec<u32> {
        let mut heap = BinaryHeap::with_capacity(k + 1);
        if k > 0 && !self.nodes.is_empty() {
            self.search(0, query, k, &accept, &mut heap);
        }
        heap.into_sorted_vec().into_iter().map(|c| c.id).collect()
    }

    fn search(
        &self,
        node: usize,
        query: &[f64],
        k: usize,
        accept: &impl Fn(u32) -> bool,
        heap: &mut BinaryHeap<Candidate>,
    ) {
        match &self.nodes[node] {
            Node::Leaf(items) => {
                for &id in items {
                    if !accept(id) {
                        continue;
                    }
                    let d2 = self.point(id).iter().zip(query).map(|(a, b)| (a - b) * (a - b)).sum();
                    let c = Candidate { d2, id };
                    if heap.len() < k {
                        heap.push(c);
                    } else if heap.peek().is_some_and(|worst| c < *worst) {
                        heap.pop();
                        heap.push(c);
                    }
                }
            }
            Node::Split { axis, value, left, right } => {
                let diff = query[*axis] - value;
                let (near, far) = if diff < 0.0 { (*left, *right) } else { (*right, *left) };
                self.search(near, query, k, accept, heap);
                let full_and_closer = heap.len() == k && heap.peek().is_some_and(|w| w.d2 <= diff * diff);
                if !full_and_closer {
                    self.search(far, query, k, accept, heap);
                }
            }
        }
    }
}
