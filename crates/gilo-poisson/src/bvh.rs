//! A bounding-volume hierarchy over line segments for closest-point queries.
//!
//! Median split on the longest axis of the centroid bounds, leaves of at most [`LEAF`] segments,
//! nodes stored depth-first with both children adjacent. A query is branch-and-bound: it visits
//! the nearer child first and skips nodes whose box is farther than the best distance so far,
//! `O(log n)` for well-spread segments.

/// Maximum number of segments in a leaf.
const LEAF: usize = 4;

/// A line segment `a + t(b − a)`, `t ∈ [0, 1]`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Seg {
    pub a: [f64; 2],
    pub d: [f64; 2],
    /// `1/|b − a|²`.
    pub inv_len2: f64,
}

impl Seg {
    pub fn new(a: [f64; 2], b: [f64; 2]) -> Self {
        let d = [b[0] - a[0], b[1] - a[1]];
        Self { a, d, inv_len2: 1.0 / (d[0] * d[0] + d[1] * d[1]) }
    }

    /// `(|p − q|², t)` for the closest point `q = a + t d`, `t = clamp((p − a)·d / |d|², 0, 1)`.
    #[inline]
    pub fn closest(&self, p: [f64; 2]) -> (f64, f64) {
        let (px, py) = (p[0] - self.a[0], p[1] - self.a[1]);
        let t = ((px * self.d[0] + py * self.d[1]) * self.inv_len2).clamp(0.0, 1.0);
        let (ex, ey) = (px - t * self.d[0], py - t * self.d[1]);
        (ex * ex + ey * ey, t)
    }

    fn bounds(&self) -> ([f64; 2], [f64; 2]) {
        let b = [self.a[0] + self.d[0], self.a[1] + self.d[1]];
        ([self.a[0].min(b[0]), self.a[1].min(b[1])], [self.a[0].max(b[0]), self.a[1].max(b[1])])
    }
}

#[derive(Debug, Clone)]
struct Node {
    lo: [f64; 2],
    hi: [f64; 2],
    /// Leaf: first index into `order`; internal: index of the left child (the right is `+1`).
    start: u32,
    /// Leaf: number of segments; internal: 0.
    count: u32,
}

impl Node {
    /// Squared distance from `p` to the box (0 inside).
    #[inline]
    fn dist2(&self, p: [f64; 2]) -> f64 {
        let dx = (self.lo[0] - p[0]).max(p[0] - self.hi[0]).max(0.0);
        let dy = (self.lo[1] - p[1]).max(p[1] - self.hi[1]).max(0.0);
        dx * dx + dy * dy
    }
}

/// The hierarchy; segment indices refer to the slice given to [`SegmentBvh::build`].
#[derive(Debug, Clone)]
pub(crate) struct SegmentBvh {
    nodes: Vec<Node>,
    order: Vec<u32>,
    segs: Vec<Seg>,
}

/// Result of a closest-point query.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Hit {
    pub dist2: f64,
    pub seg: usize,
    pub t: f64,
}

impl SegmentBvh {
    /// Builds the hierarchy over `segs` (at least one).
    pub fn build(segs: Vec<Seg>) -> Self {
        let mut order: Vec<u32> = (0..segs.len() as u32).collect();
        let mut nodes = vec![Node { lo: [0.0; 2], hi: [0.0; 2], start: 0, count: 0 }];
        build_node(&segs, &mut order, 0, 0, &mut nodes);
        Self { nodes, order, segs }
    }

    /// The closest segment to `p` among those closer than `sqrt(bound2)`, or `None`.
    pub fn closest_within(&self, p: [f64; 2], bound2: f64) -> Option<Hit> {
        self.closest_relaxed(p, bound2.sqrt(), |b| b)
    }

    /// Like [`SegmentBvh::closest_within`] (with `bound` a distance), but skipping every node
    /// whose box is at least `cut(best)` away, `best` the best distance so far. With `cut(b) ≤ b`
    /// nondecreasing, the hit is a real segment at distance `best` and every segment is at least
    /// `cut(best)` away: a node pruned earlier was beyond `cut` of a larger best.
    pub fn closest_relaxed(&self, p: [f64; 2], bound: f64, cut: impl Fn(f64) -> f64) -> Option<Hit> {
        let mut best = Hit { dist2: bound * bound, seg: usize::MAX, t: 0.0 };
        let c = if bound.is_finite() { cut(bound).max(0.0) } else { f64::INFINITY };
        let mut cut2 = c * c;
        // Depth ≤ ⌈log2 n⌉ + 1 ≤ 34 for u32 indices, and each level pushes at most one extra.
        // Entries carry their box distance, so a pop needs no second box test.
        let mut stack = [(0u32, 0.0f64); 72];
        stack[0].1 = self.nodes[0].dist2(p);
        let mut top = 1usize;
        while top > 0 {
            top -= 1;
            let (index, d2) = stack[top];
            if d2 >= cut2 {
                continue;
            }
            let node = &self.nodes[index as usize];
            if node.count > 0 {
                for &s in &self.order[node.start as usize..(node.start + node.count) as usize] {
                    let (d2, t) = self.segs[s as usize].closest(p);
                    if d2 < best.dist2 {
                        best = Hit { dist2: d2, seg: s as usize, t };
                        let c = cut(d2.sqrt()).max(0.0);
                        cut2 = c * c;
                    }
                }
            } else {
                let (l, r) = (node.start, node.start + 1);
                let (dl, dr) = (self.nodes[l as usize].dist2(p), self.nodes[r as usize].dist2(p));
                // Push the farther child first so the nearer one is visited first.
                let (near, far) = if dl <= dr { ((l, dl), (r, dr)) } else { ((r, dr), (l, dl)) };
                if far.1 < cut2 {
                    stack[top] = far;
                    top += 1;
                }
                if near.1 < cut2 {
                    stack[top] = near;
                    top += 1;
                }
            }
        }
        (best.seg != usize::MAX).then_some(best)
    }

    /// The closest segment to `p`.
    pub fn closest(&self, p: [f64; 2]) -> Hit {
        self.closest_within(p, f64::INFINITY).unwrap_or(Hit { dist2: f64::INFINITY, seg: 0, t: 0.0 })
    }
}

fn build_node(segs: &[Seg], order: &mut [u32], offset: usize, node: usize, nodes: &mut Vec<Node>) {
    let mut lo = [f64::INFINITY; 2];
    let mut hi = [f64::NEG_INFINITY; 2];
    let mut clo = [f64::INFINITY; 2];
    let mut chi = [f64::NEG_INFINITY; 2];
    for &s in order.iter() {
        let (a, b) = segs[s as usize].bounds();
        for k in 0..2 {
            lo[k] = lo[k].min(a[k]);
            hi[k] = hi[k].max(b[k]);
            let c = 0.5 * (a[k] + b[k]);
            clo[k] = clo[k].min(c);
            chi[k] = chi[k].max(c);
        }
    }
    nodes[node].lo = lo;
    nodes[node].hi = hi;
    if order.len() <= LEAF {
        nodes[node].start = offset as u32;
        nodes[node].count = order.len() as u32;
        return;
    }
    let axis = usize::from(chi[1] - clo[1] > chi[0] - clo[0]);
    let mid = order.len() / 2;
    let centre = |s: &u32| {
        let (a, b) = segs[*s as usize].bounds();
        a[axis] + b[axis]
    };
    order.select_nth_unstable_by(mid, |x, y| centre(x).total_cmp(&centre(y)));
    let left = nodes.len();
    nodes.push(Node { lo, hi, start: 0, count: 0 });
    nodes.push(Node { lo, hi, start: 0, count: 0 });
    nodes[node].start = left as u32;
    nodes[node].count = 0;
    let (a, b) = order.split_at_mut(mid);
    build_node(segs, a, offset, left, nodes);
    build_node(segs, b, offset + mid, left + 1, nodes);
}
