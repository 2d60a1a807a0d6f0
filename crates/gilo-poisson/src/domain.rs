//! 2D domains bounded by polylines, with the boundary parameter `z`.
//!
//! # Geometry
//! A domain is a list of polylines ("curves"), each closed (the last point joins the first) or
//! open. The **interior** is the even–odd interior of the closed curves: a point is inside when a
//! ray from it crosses the closed curves an odd number of times, so a closed curve inside another
//! is a hole (an internal occluder). Open curves are slits: they bound the domain (walks stop on
//! them, with values `g(z)` on them) but do not change which points are inside. A slit has two
//! faces, and each face has its own values.
//!
//! # Boundary parameter
//! `z ∈ [0, 1)` is the arc length over all curves in file order, divided by the total length
//! `L`. A closed curve is walked once, its closing segment included (`L_c` its perimeter). An open
//! curve is walked around, the way a walker sees it: out along its points on the left face (the
//! side to the left of the direction of its points), then back on the right face, so
//! `L_c` is twice its length and the two faces carry separate values. Curve `c` covers
//! `[S_c/L, (S_c + L_c)/L)` with `S_c = Σ_{c' < c} L_{c'}`, its [`ZSpan`] ([`Domain::z_spans`]).
//! Every span is periodic, with period `L_c/L`: `z → hi` approaches the point at `z = lo` (on a
//! single closed curve, `z → 1` approaches `z = 0`; around a slit, the way back ends where the
//! way out began, and the two faces meet at the far tip). Nothing joins two spans: boundary
//! values, kernels and solves treat each span on its own.
//!
//! # JSON format
//! ```json
//! {"curves": [{"points": [[x, y], ...], "closed": true}, ...]}
//! ```
//! `closed` defaults to `false`. Each curve needs at least 2 points (3 if closed), finite
//! coordinates and no zero-length segment; a closed curve whose last point repeats its first
//! has that duplicate dropped. At least one curve must be closed (else the interior is empty).
//! Unknown fields are errors. Errors name the file, the curve and the point.

use crate::bvh::{Seg, SegmentBvh};
use gilo_core::{GiloError, Result};
use gilo_image::Frame;
use gilo_image::Image;
use serde::{Deserialize, Serialize};
use std::path::Path;

pub use gilo_fit::slice::{ZSpan, span_of};

/// One polyline of a domain boundary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Curve {
    /// Vertices `[x, y]` in order.
    pub points: Vec<[f64; 2]>,
    /// Whether the last point joins the first.
    #[serde(default)]
    pub closed: bool,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct DomainFile {
    curves: Vec<Curve>,
}

/// Arc-length bookkeeping of one boundary segment.
#[derive(Debug, Clone, Copy)]
struct SegInfo {
    a: [f64; 2],
    b: [f64; 2],
    /// Arc length at `a`, from the start of the first curve.
    s0: f64,
    len: f64,
    /// Arc length at `b`, canonical: the curve's start for the closing segment of a closed curve
    /// (and for the last segment of an open curve's way back).
    end_s: f64,
    curve: u32,
    /// On an open curve, the index of the same segment on the other face (walked the other way).
    twin: Option<usize>,
    /// The curve's loop: its first segment and how many there are.
    ring: (usize, usize),
}

impl SegInfo {
    /// The unit normal to the left of the walking direction `a → b`.
    fn left_normal(&self) -> [f64; 2] {
        [-(self.b[1] - self.a[1]) / self.len, (self.b[0] - self.a[0]) / self.len]
    }
}

/// The closest boundary point to a query point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoundaryPoint {
    /// Euclidean distance from the query point.
    pub distance: f64,
    /// Boundary parameter of the closest point, in `[0, 1)`.
    pub z: f64,
    /// The closest point itself.
    pub point: [f64; 2],
    /// Index of the curve it lies on.
    pub curve: usize,
}

/// A convex corner of a closed curve: a vertex where the boundary turns by more than a given
/// angle and the domain lies inside the wedge of its two edges (its interior angle is below π).
/// Near it, the boundary values on the two edges fix u to first order ([`Corner::oblique`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Corner {
    /// The vertex.
    pub vertex: [f64; 2],
    /// Unit directions from the vertex along its two edges: the incoming edge walked back, then
    /// the outgoing one.
    pub edges: [[f64; 2]; 2],
    /// The two edges' lengths.
    pub lengths: [f64; 2],
    /// `z` at the vertex, from each edge's side (they differ only at the wrap of the curve's span).
    z_vertex: [f64; 2],
    /// `dz/ds` walking away from the vertex along each edge: `∓1/L`.
    dz_ds: [f64; 2],
}

impl Corner {
    /// The oblique coordinates `(s₁, s₂)` of `p`, `p − v = s₁e₁ + s₂e₂`, when both are positive
    /// and within their edges (`p` lies in the wedge, and its feet `v + s_k e_k` on the edges).
    /// A linear function `u` has `u(p) = u(v + s₁e₁) + u(v + s₂e₂) − u(v)`, and a linear function
    /// is harmonic: so this rule from the boundary values alone is exact for linear u and misses
    /// a smooth u by `O(s₁ s₂ |∇²u|)`.
    pub fn oblique(&self, p: [f64; 2]) -> Option<[f64; 2]> {
        let [e1, e2] = self.edges;
        let det = e1[0] * e2[1] - e1[1] * e2[0];
        let d = [p[0] - self.vertex[0], p[1] - self.vertex[1]];
        let s = [(d[0] * e2[1] - d[1] * e2[0]) / det, (e1[0] * d[1] - e1[1] * d[0]) / det];
        (s[0] > 0.0 && s[1] > 0.0 && s[0] <= self.lengths[0] && s[1] <= self.lengths[1]).then_some(s)
    }

    /// `z` of the boundary point at distance `s` from the vertex along edge `edge` (0 or 1).
    pub fn z_along(&self, edge: usize, s: f64) -> f64 {
        self.z_vertex[edge] + self.dz_ds[edge] * s
    }

    /// `z` at the vertex.
    pub fn z_at_vertex(&self) -> f64 {
        self.z_vertex[1]
    }

    /// The sine of the wedge's angle: the distance to edge `k` is `s_j · sin α` for `j ≠ k`.
    pub fn sin_angle(&self) -> f64 {
        let [e1, e2] = self.edges;
        (e1[0] * e2[1] - e1[1] * e2[0]).abs()
    }
}

/// The narrowest wedge [`Domain::convex_corners`] reports (radians): below it the oblique
/// coordinates lose their precision.
const MIN_CORNER_ANGLE: f64 = 1e-3;

/// Where [`Domain::convex_corners`] tests the wedge's inside: this fraction of the shorter edge
/// along the bisector.
const CORNER_PROBE: f64 = 1e-3;

/// A validated domain with its segment hierarchy; see the [module docs](self).
#[derive(Debug, Clone)]
pub struct Domain {
    curves: Vec<Curve>,
    segs: Vec<SegInfo>,
    bvh: SegmentBvh,
    total_length: f64,
    bbox: [f64; 4],
}

impl Domain {
    /// A domain from curves, validated as described in the [module docs](self).
    pub fn new(curves: Vec<Curve>) -> Result<Self> {
        let curves = normalise(curves).map_err(GiloError::InvalidArgument)?;
        Ok(Self::build(curves))
    }

    /// Parses the JSON format of the [module docs](self).
    pub fn from_json_str(text: &str) -> Result<Self> {
        let file: DomainFile =
            serde_json::from_str(text).map_err(|e| GiloError::Format(format!("invalid domain JSON: {e}")))?;
        let curves = normalise(file.curves).map_err(GiloError::Format)?;
        Ok(Self::build(curves))
    }

    /// Reads a domain JSON file; errors name the file.
    pub fn from_file(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| GiloError::Io(e).in_file(path))?;
        Self::from_json_str(&text).map_err(|e| e.in_file(path))
    }

    /// A built-in domain by name: `disk`, `square`, `occluder`, `open-curve`, `star` or `octopus`
    /// (see [`Domain::BUILTINS`]).
    pub fn builtin(name: &str) -> Result<Self> {
        let curves = crate::shapes::builtin(name).ok_or_else(|| {
            GiloError::InvalidArgument(format!("unknown built-in domain {name:?} (one of {:?})", Self::BUILTINS))
        })?;
        Self::new(curves)
    }

    /// Names accepted by [`Domain::builtin`].
    pub const BUILTINS: [&'static str; 6] = crate::shapes::NAMES;

    /// A built-in name, else a JSON file path (the CLI's `--domain D`).
    pub fn load(spec: &str) -> Result<Self> {
        if Self::BUILTINS.contains(&spec) { Self::builtin(spec) } else { Self::from_file(Path::new(spec)) }
    }

    /// The JSON text of this domain (the format of the [module docs](self)).
    pub fn to_json(&self) -> String {
        serde_json::to_string(&DomainFile { curves: self.curves.clone() }).unwrap_or_default()
    }

    fn build(curves: Vec<Curve>) -> Self {
        let mut segs = Vec::new();
        let mut s = 0.0;
        for (c, curve) in curves.iter().enumerate() {
            // The loop of points a walker goes round: a closed curve once, an open one out and back.
            let n = curve.points.len();
            let ring: Vec<[f64; 2]> = if curve.closed {
                curve.points.iter().chain(&curve.points[..1]).copied().collect()
            } else {
                curve.points.iter().chain(curve.points.iter().rev().skip(1)).copied().collect()
            };
            let (start, first, count) = (s, segs.len(), ring.len() - 1);
            for k in 0..count {
                let (a, b) = (ring[k], ring[k + 1]);
                let len = (b[0] - a[0]).hypot(b[1] - a[1]);
                let end_s = if k + 1 == count { start } else { s + len };
                // Segment k of the way out is segment count − 1 − k of the way back.
                let twin = (!curve.closed).then_some(first + count - 1 - k);
                segs.push(SegInfo { a, b, s0: s, len, end_s, curve: c as u32, twin, ring: (first, count) });
                s += len;
            }
            debug_assert!(curve.closed || count == 2 * (n - 1));
        }
        let mut bbox = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
        for p in curves.iter().flat_map(|c| &c.points) {
            bbox = [bbox[0].min(p[0]), bbox[1].min(p[1]), bbox[2].max(p[0]), bbox[3].max(p[1])];
        }
        let bvh = SegmentBvh::build(segs.iter().map(|s| Seg::new(s.a, s.b)).collect());
        Self { curves, segs, bvh, total_length: s, bbox }
    }

    /// The curves, after validation (closing duplicates dropped).
    pub fn curves(&self) -> &[Curve] {
        &self.curves
    }

    /// Total boundary length `L = Σ_c L_c` (an open curve's length counted once per face).
    pub fn total_length(&self) -> f64 {
        self.total_length
    }

    /// Number of boundary segments (an open curve's once per face).
    pub fn segment_count(&self) -> usize {
        self.segs.len()
    }

    /// `(x0, y0, x1, y1)`, the bounding box of all curve points.
    pub fn bbox(&self) -> [f64; 4] {
        self.bbox
    }

    /// Length of the bbox diagonal `√((x1 − x0)² + (y1 − y0)²)`.
    pub fn diagonal(&self) -> f64 {
        (self.bbox[2] - self.bbox[0]).hypot(self.bbox[3] - self.bbox[1])
    }

    /// The span of `z` of each curve, in file order: `[S_c/L, (S_c + L_c)/L)`, periodic on every
    /// curve (an open one is walked around; see the [module docs](self)); the last ends at
    /// exactly 1.
    pub fn z_spans(&self) -> Vec<ZSpan> {
        let mut spans = Vec::with_capacity(self.curves.len());
        let mut s = 0.0;
        for c in 0..self.curves.len() {
            let len: f64 = self.segs.iter().filter(|seg| seg.curve as usize == c).map(|seg| seg.len).sum();
            let lo = s / self.total_length;
            s += len;
            let hi = if c + 1 == self.curves.len() { 1.0 } else { s / self.total_length };
            spans.push(ZSpan { lo, hi, closed: true });
        }
        spans
    }

    /// The boundary point at parameter `z` (taken modulo 1): arc length `s = (z mod 1)·L`.
    pub fn point_at(&self, z: f64) -> [f64; 2] {
        let s = z.rem_euclid(1.0) * self.total_length;
        let k = self.segs.partition_point(|seg| seg.s0 <= s).saturating_sub(1);
        let seg = &self.segs[k];
        let t = ((s - seg.s0) / seg.len).clamp(0.0, 1.0);
        [seg.a[0] + t * (seg.b[0] - seg.a[0]), seg.a[1] + t * (seg.b[1] - seg.a[1])]
    }

    /// `z = (s0 + t·len)/L` of the point at fraction `t` of segment `k`; the end of a curve's loop
    /// maps to its start, and the result lies in `[0, 1)`.
    fn z_on(&self, k: usize, t: f64) -> f64 {
        let seg = &self.segs[k];
        let s = if t >= 1.0 { seg.end_s } else { seg.s0 + t * seg.len };
        (s / self.total_length).clamp(0.0, 1.0 - f64::EPSILON)
    }

    /// `(distance, z)` of the closest boundary point to `p` (BVH over segments).
    pub fn closest(&self, p: [f64; 2]) -> (f64, f64) {
        let b = self.closest_point(p);
        (b.distance, b.z)
    }

    /// The closest boundary point to `p`, with its distance, `z` and curve.
    pub fn closest_point(&self, p: [f64; 2]) -> BoundaryPoint {
        self.boundary_point(p, self.bvh.closest(p))
    }

    /// The closest boundary point to `p` given that one lies within `bound` (a hint that prunes
    /// the search; falls back to the full search if none is found within it).
    pub fn closest_point_within(&self, p: [f64; 2], bound: f64) -> BoundaryPoint {
        match self.bvh.closest_within(p, bound * bound) {
            Some(hit) => self.boundary_point(p, hit),
            None => self.closest_point(p),
        }
    }

    /// The closest boundary point to `p` if one lies within `bound`, else `None` (a pruned search
    /// that never falls back to the full one).
    pub fn closest_point_if_within(&self, p: [f64; 2], bound: f64) -> Option<BoundaryPoint> {
        self.bvh.closest_within(p, bound * bound).map(|hit| self.boundary_point(p, hit))
    }

    /// Bounds `(lower, upper)` on the distance `d` from `p` to the boundary, `lower ≤ d ≤ upper`
    /// with `lower = upper − slack(upper)`, from a search that skips nodes at least
    /// `b − slack(b)` away (`b` the best distance so far); `hint ≥ d` prunes it further.
    /// `b − slack(b)` must be nondecreasing with `0 ≤ slack(b) ≤ b`; `slack = 0` gives the exact
    /// distance. Far from the boundary (where many segments are about equally close, e.g. the
    /// centre of a disk) a positive slack makes the search much cheaper.
    pub fn distance_bounds(&self, p: [f64; 2], hint: f64, slack: impl Fn(f64) -> f64) -> (f64, f64) {
        let cut = |b: f64| b - slack(b).clamp(0.0, b);
        let hit = self.bvh.closest_relaxed(p, hint, cut).or_else(|| self.bvh.closest_relaxed(p, f64::INFINITY, cut));
        let upper = hit.map_or(f64::INFINITY, |h| h.dist2.sqrt());
        (cut(upper).max(0.0), upper)
    }

    /// The boundary point of `hit` as seen from `p`: on an open curve, the face `p` is on (the
    /// segment walked with `p` on its left; both faces share the geometry). At a vertex, where the
    /// segments on both sides of it tie, the side is that of the sum of the two segments' left
    /// normals, so a bend sharper than 90° still gets the right face. A point exactly on the
    /// curve's line gets the face of the segment the search returned.
    fn boundary_point(&self, p: [f64; 2], hit: crate::bvh::Hit) -> BoundaryPoint {
        let (mut k, mut t) = (hit.seg, hit.t);
        let seg = &self.segs[k];
        if let Some(twin) = seg.twin {
            let (first, count) = seg.ring;
            // The neighbour in walking order at a vertex (none inside the segment).
            let step = |j: usize, forward: bool| first + (j - first + if forward { 1 } else { count - 1 }) % count;
            let neighbour = if t >= 1.0 {
                Some(step(k, true))
            } else if t <= 0.0 {
                Some(step(k, false))
            } else {
                None
            };
            let v = if t >= 1.0 { seg.b } else { seg.a };
            let mut n = seg.left_normal();
            if let Some(j) = neighbour {
                let m = self.segs[j].left_normal();
                let sum = [n[0] + m[0], n[1] + m[1]];
                // At a tip the neighbour is the same segment walked back: the normals cancel.
                if sum[0].hypot(sum[1]) > 1e-9 {
                    n = sum;
                }
            }
            if (p[0] - v[0]) * n[0] + (p[1] - v[1]) * n[1] < 0.0 {
                (k, t) = (twin, 1.0 - t);
            }
        }
        let seg = &self.segs[k];
        let point = [seg.a[0] + t * (seg.b[0] - seg.a[0]), seg.a[1] + t * (seg.b[1] - seg.a[1])];
        BoundaryPoint { distance: hit.dist2.sqrt(), z: self.z_on(k, t), point, curve: seg.curve as usize }
    }

    /// The closest boundary point by testing every segment (`O(n)`, for tests and checks).
    pub fn closest_brute_force(&self, p: [f64; 2]) -> BoundaryPoint {
        let mut best = crate::bvh::Hit { dist2: f64::INFINITY, seg: 0, t: 0.0 };
        for (k, s) in self.segs.iter().enumerate() {
            let (d2, t) = Seg::new(s.a, s.b).closest(p);
            if d2 < best.dist2 {
                best = crate::bvh::Hit { dist2: d2, seg: k, t };
            }
        }
        self.boundary_point(p, best)
    }

    /// x-coordinates where the closed curves cross the horizontal line at height `y`.
    ///
    /// Segment `(a, b)` crosses when `(a_y > y) ≠ (b_y > y)`, at
    /// `x = a_x + (y − a_y)(b_x − a_x)/(b_y − a_y)`; the half-open rule counts a vertex once.
    fn crossings(&self, y: f64, out: &mut Vec<f64>) {
        out.clear();
        for s in &self.segs {
            if self.curves[s.curve as usize].closed && ((s.a[1] > y) != (s.b[1] > y)) {
                out.push(s.a[0] + (y - s.a[1]) * (s.b[0] - s.a[0]) / (s.b[1] - s.a[1]));
            }
        }
    }

    /// Area of the interior of [`Domain::contains`] (even–odd, so holes subtract and crossing
    /// curves count as the crossing rule does): `Σ_r Δy · Σ (x_{2i+1} − x_{2i})` over 4096 rows at
    /// `y_r`, the sorted closed-curve crossings of each row paired into inside intervals (the
    /// midpoint rule in y, exact in x).
    pub fn area(&self) -> f64 {
        const ROWS: usize = 4096;
        let [_, y0, _, y1] = self.bbox;
        let dy = (y1 - y0) / ROWS as f64;
        let mut xs = Vec::new();
        (0..ROWS)
            .map(|r| {
                self.crossings(y0 + (r as f64 + 0.5) * dy, &mut xs);
                xs.sort_by(f64::total_cmp);
                xs.chunks_exact(2).map(|p| p[1] - p[0]).sum::<f64>() * dy
            })
            .sum()
    }

    /// Even–odd interior test: `p` is inside when an odd number of closed-curve crossings of
    /// its horizontal line lie at `x > p_x`.
    pub fn contains(&self, p: [f64; 2]) -> bool {
        let mut xs = Vec::new();
        self.crossings(p[1], &mut xs);
        xs.iter().filter(|&&x| x > p[0]).count() % 2 == 1
    }

    /// Interior flags of the pixel centres of `grid` (flat index `j·W + i`), by scanlines with
    /// the same crossing rule as [`Domain::contains`].
    pub fn interior(&self, grid: &Frame) -> Vec<bool> {
        let mut inside = vec![false; grid.pixels()];
        let mut xs = Vec::new();
        for (j, row) in inside.chunks_mut(grid.width as usize).enumerate() {
            let y = grid.pixel_centre(0, j as u32)[1];
            self.crossings(y, &mut xs);
            xs.sort_by(f64::total_cmp);
            for (i, v) in row.iter_mut().enumerate() {
                let x = grid.pixel_centre(i as u32, j as u32)[0];
                let right = xs.len() - xs.partition_point(|&c| c <= x);
                *v = right % 2 == 1;
            }
        }
        inside
    }

    /// The convex corners of the closed curves where the boundary turns by more than `min_turn`
    /// radians (so the wedge's interior angle is below `π − min_turn`): the domain holds the
    /// wedge's bisector next to the vertex. Reflex corners (the domain outside the wedge) and the
    /// vertices of open curves are not corners here.
    pub fn convex_corners(&self, min_turn: f64) -> Vec<Corner> {
        let mut corners = Vec::new();
        for (k, out) in self.segs.iter().enumerate() {
            let (first, count) = out.ring;
            if out.twin.is_some() || count < 3 {
                continue;
            }
            let incoming = &self.segs[first + (k - first + count - 1) % count];
            let v = out.a;
            let e1 = [(incoming.a[0] - v[0]) / incoming.len, (incoming.a[1] - v[1]) / incoming.len];
            let e2 = [(out.b[0] - v[0]) / out.len, (out.b[1] - v[1]) / out.len];
            let angle = (e1[0] * e2[0] + e1[1] * e2[1]).clamp(-1.0, 1.0).acos();
            if !(MIN_CORNER_ANGLE..std::f64::consts::PI - min_turn).contains(&angle) {
                continue;
            }
            let bisector = [e1[0] + e2[0], e1[1] + e2[1]];
            let step = CORNER_PROBE * incoming.len.min(out.len) / bisector[0].hypot(bisector[1]);
            if !self.contains([v[0] + step * bisector[0], v[1] + step * bisector[1]]) {
                continue;
            }
            let l = self.total_length;
            corners.push(Corner {
                vertex: v,
                edges: [e1, e2],
                lengths: [incoming.len, out.len],
                z_vertex: [(incoming.s0 + incoming.len) / l, out.s0 / l],
                dz_ds: [-1.0 / l, 1.0 / l],
            });
        }
        corners
    }

    /// The pixel grid `W×H` over this domain's bbox.
    pub fn grid(&self, width: u32, height: u32) -> Result<Frame> {
        Frame::new(width, height, self.bbox)
    }

    /// The interior mask as a W×H×1 image over the bbox: 1 inside, 0 outside.
    pub fn mask_image(&self, width: u32, height: u32) -> Result<Image> {
        let grid = self.grid(width, height)?;
        let data = self.interior(&grid).into_iter().map(|b| if b { 1.0 } else { 0.0 }).collect();
        Image::from_data(width, height, 1, data)
    }
}

/// Validates curves and drops a closing duplicate point; the message names curve and point.
fn normalise(mut curves: Vec<Curve>) -> std::result::Result<Vec<Curve>, String> {
    if curves.is_empty() {
        return Err("a domain needs at least one curve".into());
    }
    for (c, curve) in curves.iter_mut().enumerate() {
        if let Some(k) = curve.points.iter().position(|p| !p[0].is_finite() || !p[1].is_finite()) {
            return Err(format!("curve {c}, point {k}: coordinates must be finite, got {:?}", curve.points[k]));
        }
        if curve.closed && curve.points.len() > 1 && curve.points.first() == curve.points.last() {
            curve.points.pop();
        }
        let need = if curve.closed { 3 } else { 2 };
        if curve.points.len() < need {
            let kind = if curve.closed { "closed" } else { "open" };
            return Err(format!("curve {c}: a {kind} curve needs at least {need} points, got {}", curve.points.len()));
        }
        let n = curve.points.len();
        let count = if curve.closed { n } else { n - 1 };
        for k in 0..count {
            let (a, b) = (curve.points[k], curve.points[(k + 1) % n]);
            if a == b {
                return Err(format!("curve {c}: zero-length segment from point {k} to point {}", (k + 1) % n));
            }
        }
    }
    if !curves.iter().any(|c| c.closed) {
        return Err("a domain needs at least one closed curve (its interior is that of the closed curves)".into());
    }
    Ok(curves)
}
