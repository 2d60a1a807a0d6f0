//! The boundary layer of a solve: within about one reference pixel of the boundary, u is
//! interpolated along the boundary's normal between its exact boundary value and the kernel's
//! solution further in.
//!
//! # Why
//! The harmonic measure `P(x, z)` narrows to a point as `x` reaches the boundary (its width is
//! `x`'s distance `d`), so no kernel fitted on a grid resolves it within a reference pixel of the
//! boundary. Measured on the star's shipped kernel at 128² against WoS at 16384 walks, the pixels
//! within one pixel of the boundary (7% of the interior) held half the squared error of a wide
//! lobe. Yet there u is known best of all: `u → g(z*)` as `d → 0`, with `z*` the closest
//! boundary point, and u is smooth along the normal where g is smooth.
//!
//! # What
//! For an interior pixel centre `x` closer than the layer's width `w` to the boundary, with
//! closest point `p*` (boundary parameter `z*`) and `n = (x − p*)/d`, the solve's value is
//! replaced by the quadratic through `(0, g(z*))`, `(t₁, u(p* + t₁n))` and
//! `(t₂, u(p* + t₂n))` evaluated at `d`, with `t₁ = w + 1.5` output pixels and `t₂ = t₁ + 1`
//! pixel (the probes' u is the image bilinearly interpolated). This is the normal interpolation
//! of boundary-integral solvers' near-boundary evaluation (e.g. Ying, Biros and Zorin 2006),
//! with the kernel's image as the far field. It stays linear in g, and constants stay as the
//! normalised solve gives them (a constant's quadratic is the constant, to the tolerance of the
//! boundary values' fit).
//!
//! A probe is unusable when its four bilinear taps are not all interior pixels outside the
//! layer, when some boundary lies within `0.95 t` of it (a thin arm, a corner), or when some
//! boundary crosses the segment from `x` to it (a wall at a shallow angle). Then the line
//! through `(0, g(z*))` and the first probe is used when only the second is unusable. When the
//! first is unusable and the ray from `x` along `n` meets a far wall within `2 t₁` of `p*` (a
//! gap: a thin arm, a narrow channel; found by sphere tracing, so the segment between the walls
//! lies inside the domain), u is the line between `g(z*)` and g at that wall, `z_far` being the
//! face the ray meets. Otherwise the pixel is left as the kernel gives it. So the layer never
//! reads a corrected value or the far side of a slit. Pixels whose closest point (or far wall)
//! is a slit's tip are left too.
//!
//! **Convex corners.** Where a closed curve turns by more than [`CORNER_TURN`] at a vertex `v`
//! with the domain inside the wedge of its edges `e₁`, `e₂` ([`Domain::convex_corners`]), the
//! normal's probes come close to the other edge. A layer pixel whose closest point lies on the
//! two edges, with oblique coordinates `x − v = s₁e₁ + s₂e₂` within twice its probe's `q` of the
//! vertex, takes the corner rule `R(x) = g(v + s₁e₁) + g(v + s₂e₂) − g(v)`, exact for a linear
//! u, plus `(s₁s₂/q²)(u(p) − R(p))` from one probe `p = v + q(e₁ + e₂)` on the bisector, a first
//! probe's distance from both edges (the `s₁s₂` term, which vanishes on both edges, is the one
//! the edges cannot fix). Without a usable probe, `R` alone. Measured on the shipped open curve
//! at 128², the worst pixel of Re (x+iy)³ went from 6.1% of the peak (at the square's corner) to
//! 3.7% (inside, the kernel's); on the occluder from 3.7% to 1.5%.
//!
//! The gap's line matters where a domain is thinner than a few reference pixels, where no probe
//! fits and the kernel cannot resolve the harmonic measure: on a quick octopus kernel (64², 1200
//! lobes) at 128², 1172 of 2180 layer pixels were left, and the interior rel L2 on x² − y²,
//! Re (x+iy)³ and eˣ cos y read 14 / 22 / 9.5%, worst pixel 100% of the peak; across the gaps it
//! reads 0.57 / 0.59 / 0.22%. On the shipped star it took x² − y² from 0.57% to 0.41% (worst
//! pixel 2.1% → 0.7%); the other kernels leave almost no pixel to it.
//!
//! **Thin gaps beyond the layer.** Where the gap along the normal, from the nearer wall to the
//! far one, is narrower than [`THIN_GAP_WIDTHS`] layer widths, the reference held at most three
//! pixel centres across it, and the kernel fitted to them blurs u across it however many lobes
//! it has. Such pixels beyond the layer take the same line between the walls' values, which
//! misses u by `O(W² ∂²u/∂s²)` across a gap of width `W`. Measured on the shipped octopus (64²
//! reference, 3000 lobes), where 100 pixels qualify at 128² and 376 at 256²:
//! - x² − y², Re (x+iy)³ and eˣ cos y at 128²: 0.44 / 0.52 / 0.16% → 0.40 / 0.48 / 0.15% interior
//!   rel L2, worst pixel 1.2 / 1.2 / 0.3% → 0.9 / 1.1 / 0.3% of the peak; at 256²
//!   0.47 / 0.51 / 0.16% → 0.43 / 0.47 / 0.16%, worst pixel 1.2 / 1.2 / 0.3% → 0.9 / 0.9 / 0.3%.
//! - Against WoS at 4096 walks, 128²: the narrow spike 2.39% → 2.28%, the sum of several
//!   1.92% → 1.86%, the wide lobe 1.024% → 1.022%.
//! - Gaps up to 4 and 5 widths made the spike worse (2.52%, 3.34%): there the line's `W²` term
//!   outgrows the kernel's error.
//!
//! No gap of the star (128² reference), the occluder, the open curve or the disk qualifies.
//!
//! The layer needs a normalised solve (the probes' u must be the solution, not the raw
//! `K[g]`), so [`crate::Solver`] builds it only when the settings normalise.
//!
//! `w` is one reference pixel of the kernel (its `provenance.reference` grid over the domain's
//! bounding box), and at least half an output pixel.

use crate::domain::Domain;
use gilo_core::Mixture;
use gilo_image::{Frame, Image};
use rayon::prelude::*;

/// Output pixels from the layer's edge to the first probe, so that a probe's bilinear taps
/// (within √2 pixels of it) can lie outside the layer; each tap is still checked.
const PROBE_MARGIN_PIXELS: f64 = 1.5;

/// The fraction of a probe's distance `t` along the normal that must be free of boundary around
/// it, else it is unusable.
const PROBE_CLEARANCE: f64 = 0.95;

/// A gap narrower than this many reference pixels (layer widths), measured along the normal
/// from the nearer wall, is beyond the kernel's resolution: its pixels beyond the layer take the
/// line between the walls' values too (module docs).
pub const THIN_GAP_WIDTHS: f64 = 3.0;

/// The corner rule holds within this many of its probe's oblique coordinates `q` of the vertex
/// (in both oblique coordinates); farther along an edge, in a channel say, the normal's
/// interpolation or a gap's line takes over.
const CORNER_REACH: f64 = 2.0;

/// A pixel's closest point is on a corner's edges when their distance matches to this many pixels.
const CORNER_MATCH: f64 = 1e-9;

/// A pixel centre this close to the boundary (in pixels) is on it: its value is `g(z*)`.
const ON_BOUNDARY: f64 = 1e-9;

/// A closest point this close in z to a slit's tip is the tip itself.
const TIP_Z: f64 = 1e-9;

/// `(curve, z)` of both tips of every slit: its span's start (which is also its end) and middle,
/// where its two faces meet.
fn slit_tips(domain: &Domain) -> Vec<(usize, f64)> {
    let spans = domain.z_spans();
    let open = domain.curves().iter().zip(&spans).enumerate().filter(|(_, (curve, _))| !curve.closed);
    open.flat_map(|(c, (_, span))| [(c, span.lo), (c, span.hi), (c, 0.5 * (span.lo + span.hi))]).collect()
}

/// The layer's width for a kernel fitted on a `width × height` reference grid over `bbox`: one
/// reference pixel, the larger side of it.
pub fn layer_width(bbox: [f64; 4], width: u32, height: u32) -> f64 {
    let [x0, y0, x1, y1] = bbox;
    ((x1 - x0) / f64::from(width)).max((y1 - y0) / f64::from(height))
}

/// One corrected pixel: `u[pixel] = Σ weight · g(z) + Σ weight · image[tap]` over its boundary
/// values `(z, weight)` (one along the normal, two across a gap, up to six at a corner) and its
/// taps; unused slots weigh 0.
#[derive(Debug, Clone, Copy)]
struct LayerPixel {
    pixel: u32,
    values: [(f64, f64); 6],
    taps: [(u32, f64); 8],
}

/// An unused boundary-value slot of a [`LayerPixel`].
const NO_VALUE: (f64, f64) = (0.0, 0.0);

/// How a layer pixel is interpolated along its normal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Interpolation {
    /// The quadratic through g and two probes (or g itself, on the boundary).
    Quadratic,
    /// The line through g and the first probe.
    Line,
    /// The line between g at the two walls of a gap at most twice the first probe's distance wide.
    Gap,
    /// The corner rule: g at the pixel's feet on a convex corner's two edges, less g at the vertex.
    Corner,
}

/// The boundary turns by more than this (radians) at a vertex that the layer treats as a corner:
/// 20°, so that polygons standing for smooth curves keep the normal interpolation.
pub const CORNER_TURN: f64 = std::f64::consts::PI / 9.0;

/// The distance from `p` to the segment from `v` along the unit direction `e` for `len`.
fn distance_to_edge(p: [f64; 2], v: [f64; 2], e: [f64; 2], len: f64) -> f64 {
    let d = [p[0] - v[0], p[1] - v[1]];
    let t = (d[0] * e[0] + d[1] * e[1]).clamp(0.0, len);
    (d[0] - t * e[0]).hypot(d[1] - t * e[1])
}

/// Sphere tracing stops this close to the far wall of a gap (pixels).
const GAP_HIT_PIXELS: f64 = 1e-3;

/// Sphere-tracing steps to the far wall of a gap, at most.
const GAP_STEPS: usize = 64;

/// The far wall of a gap: the first boundary point along the ray `x + s n` (`s > 0`) within
/// `limit`, by sphere tracing (each step is the distance to the boundary, so no wall is passed)
/// until the boundary is nearer than `eps`. Returns `s` and the closest boundary point of the last
/// step, which lies on `x`'s side of the far wall (so a slit's face is the one `x` sees).
fn far_wall(
    domain: &Domain,
    x: [f64; 2],
    n: [f64; 2],
    limit: f64,
    eps: f64,
) -> Option<(f64, crate::domain::BoundaryPoint)> {
    let mut s = 0.0;
    for _ in 0..GAP_STEPS {
        let y = [x[0] + s * n[0], x[1] + s * n[1]];
        let b = domain.closest_point_if_within(y, limit - s)?;
        if b.distance < eps {
            return Some((s, b));
        }
        s += b.distance;
    }
    None
}

/// The layer of one solve size: which pixels it corrects and how (module docs).
#[derive(Debug, Clone)]
pub struct BoundaryLayer {
    pixels: Vec<LayerPixel>,
    /// Layer pixels left uncorrected (a probe too close to another part of the boundary, or a tap
    /// outside the domain or in the layer).
    skipped: usize,
    /// Corrected pixels whose second probe was unusable: the line through the first.
    linear: usize,
    /// Corrected pixels whose first probe was unusable for a wall nearer than it along the
    /// normal: the line between g at the two walls.
    gaps: usize,
    /// Corrected pixels beyond the layer in a gap narrower than [`THIN_GAP_WIDTHS`] layer
    /// widths: the line between g at the two walls.
    thin_gaps: usize,
    /// Corrected pixels near a convex corner: the corner rule.
    corners: usize,
}

impl BoundaryLayer {
    /// The layer of width `width` (world units) over `frame`, for the `interior` pixels.
    pub fn new(domain: &Domain, frame: &Frame, interior: &[bool], width: f64) -> Self {
        let pixel = frame.pixel_size()[0].abs().max(frame.pixel_size()[1].abs());
        let width = width.max(0.5 * pixel);
        let (t1, t2) = (width + PROBE_MARGIN_PIXELS * pixel, width + (PROBE_MARGIN_PIXELS + 1.0) * pixel);
        let thin_gap = THIN_GAP_WIDTHS * width;
        // A thin gap's pixel is at most half its width from the nearer wall.
        let reach = (t2 + 2.0 * pixel).max(0.5 * thin_gap);
        let near: Vec<Option<crate::domain::BoundaryPoint>> = (0..frame.pixels())
            .into_par_iter()
            .map(|i| if interior[i] { domain.closest_point_if_within(frame.centre_of(i), reach) } else { None })
            .collect();
        let tips = slit_tips(domain);
        let at_tip = |c: usize, z: f64| tips.iter().any(|&(curve, tip)| curve == c && (z - tip).abs() < TIP_Z);
        let plain = |i: usize, b: &crate::domain::BoundaryPoint| LayerPixel {
            pixel: i as u32,
            values: [(b.z, 1.0), NO_VALUE, NO_VALUE, NO_VALUE, NO_VALUE, NO_VALUE],
            taps: [(0, 0.0); 8],
        };
        // The line between the walls' values through pixel `i` (closest point `b`, off the
        // boundary), when the ray along its normal meets a far wall, not a slit's tip, within
        // `limit` of the near one; the segment between the walls lies inside the domain.
        let across_gap = |i: usize, b: &crate::domain::BoundaryPoint, limit: f64| -> Option<LayerPixel> {
            let (x, d) = (frame.centre_of(i), b.distance);
            let n = [(x[0] - b.point[0]) / d, (x[1] - b.point[1]) / d];
            let (s, far) = far_wall(domain, x, n, limit - d, GAP_HIT_PIXELS * pixel)?;
            if at_tip(far.curve, far.z) {
                return None;
            }
            Some(LayerPixel {
                values: [(b.z, s / (d + s)), (far.z, d / (d + s)), NO_VALUE, NO_VALUE, NO_VALUE, NO_VALUE],
                ..plain(i, b)
            })
        };
        // Pixels beyond the layer in a gap narrower than `thin_gap`.
        let thin: Vec<Option<LayerPixel>> = near
            .par_iter()
            .enumerate()
            .map(|(i, b)| {
                let b = b.filter(|b| b.distance >= width && b.distance < 0.5 * thin_gap && !at_tip(b.curve, b.z))?;
                across_gap(i, &b, thin_gap)
            })
            .collect();
        // Probes read the kernel's solution, also at a thin gap's pixels (every corrected value
        // is computed from the uncorrected image).
        let outside_layer = |i: usize| interior[i] && near[i].is_none_or(|b| b.distance >= width);
        // The corner rule (module docs) for pixel `i` whose closest point `b` lies on the two
        // edges of a convex corner, the nearest such corner.
        let corners = domain.convex_corners(CORNER_TURN);
        let at_corner = |i: usize, b: &crate::domain::BoundaryPoint| -> Option<LayerPixel> {
            let x = frame.centre_of(i);
            let on_edges = |c: &&crate::domain::Corner| {
                let near = (0..2)
                    .map(|k| distance_to_edge(x, c.vertex, c.edges[k], c.lengths[k]))
                    .fold(f64::INFINITY, f64::min);
                (near - b.distance).abs() <= CORNER_MATCH * pixel
            };
            // The oblique coordinate q of the corner's probe on the bisector, a first probe's
            // distance from both edges.
            let reach = |c: &crate::domain::Corner| t1 / c.sin_angle();
            let near_vertex = |c: &&crate::domain::Corner| {
                c.oblique(x).is_some_and(|s| s[0].max(s[1]) <= CORNER_REACH * reach(c)) && on_edges(c)
            };
            let distance = |c: &&crate::domain::Corner| (x[0] - c.vertex[0]).hypot(x[1] - c.vertex[1]);
            let corner = corners.iter().filter(near_vertex).min_by(|a, b| distance(a).total_cmp(&distance(b)))?;
            let rule = |[s1, s2]: [f64; 2], weight: f64| {
                [(corner.z_along(0, s1), weight), (corner.z_along(1, s2), weight), (corner.z_at_vertex(), -weight)]
            };
            let s = corner.oblique(x)?;
            let [a, b1, c] = rule(s, 1.0);
            // The probe's misfit to the rule gives the s₁s₂ term, scaled by s₁s₂/q².
            let q = reach(corner);
            let probe = [
                corner.vertex[0] + q * (corner.edges[0][0] + corner.edges[1][0]),
                corner.vertex[1] + q * (corner.edges[0][1] + corner.edges[1][1]),
            ];
            let usable = corner.oblique(probe).is_some()
                && domain.closest_point_if_within(probe, PROBE_CLEARANCE * t1).is_none();
            let taps = bilinear_taps(frame, probe)
                .filter(|taps| usable && taps.iter().all(|&(k, _)| outside_layer(k as usize)));
            let Some(taps) = taps else {
                return Some(LayerPixel { values: [a, b1, c, NO_VALUE, NO_VALUE, NO_VALUE], ..plain(i, b) });
            };
            let scale = s[0] * s[1] / (q * q);
            let [d, e, f] = rule([q, q], -scale);
            let mut weighted = [(0u32, 0.0f64); 8];
            for (slot, &(k, w)) in weighted.iter_mut().zip(&taps) {
                *slot = (k, scale * w);
            }
            Some(LayerPixel { values: [a, b1, c, d, e, f], taps: weighted, ..plain(i, b) })
        };
        // A corrected pixel, and how it is interpolated.
        let layer_pixel = |i: usize, b: &crate::domain::BoundaryPoint| -> Option<(LayerPixel, Interpolation)> {
            if at_tip(b.curve, b.z) {
                return None;
            }
            let d = b.distance;
            if d <= ON_BOUNDARY * pixel {
                return Some((plain(i, b), Interpolation::Quadratic));
            }
            // By a convex corner, the corner rule (its error is third order in the distances
            // to the edges; the normal's probes would come close to the other edge).
            if let Some(p) = at_corner(i, b) {
                return Some((p, Interpolation::Corner));
            }
            let x = frame.centre_of(i);
            let n = [(x[0] - b.point[0]) / d, (x[1] - b.point[1]) / d];
            let along = |t: f64| [b.point[0] + t * n[0], b.point[1] + t * n[1]];
            let probe_taps = |t: f64| {
                let p = along(t);
                // The ball around the probe holds its taps (√2 pixels < 0.95 t); the ball on the
                // segment from x to the probe holds that segment, so no wall crosses it, however
                // shallow its angle.
                let clear = domain.closest_point_if_within(p, PROBE_CLEARANCE * t).is_none()
                    && domain.closest_point_if_within(along(0.5 * (d + t)), 0.5 * (t - d)).is_none();
                bilinear_taps(frame, p).filter(|taps| clear && taps.iter().all(|&(k, _)| outside_layer(k as usize)))
            };
            let Some(a) = probe_taps(t1) else {
                // A gap at most twice the first probe's distance wide (a thin arm, a slit's
                // side): the line between the two walls' values through x, which lies between
                // them on a segment inside the domain.
                return across_gap(i, b, 2.0 * t1).map(|p| (p, Interpolation::Gap));
            };
            // The quadratic through two probes, else the line through the nearer one.
            let (weight_g, probes, kind) = match probe_taps(t2) {
                Some(c) => {
                    let [l0, l1, l2] = lagrange_weights(d, [0.0, t1, t2]);
                    (l0, [(a, l1), (c, l2)], Interpolation::Quadratic)
                }
                None => (1.0 - d / t1, [(a, d / t1), (a, 0.0)], Interpolation::Line),
            };
            let mut taps = [(0u32, 0.0f64); 8];
            for (slot, (tap, w)) in taps.iter_mut().zip(probes.iter().flat_map(|(t, l)| t.map(|(k, w)| (k, l * w)))) {
                *slot = (tap, w);
            }
            Some((
                LayerPixel {
                    values: [(b.z, weight_g), NO_VALUE, NO_VALUE, NO_VALUE, NO_VALUE, NO_VALUE],
                    taps,
                    ..plain(i, b)
                },
                kind,
            ))
        };
        let in_layer: Vec<Option<(LayerPixel, Interpolation)>> = near
            .par_iter()
            .enumerate()
            .filter_map(|(i, b)| b.filter(|b| b.distance < width).map(|b| layer_pixel(i, &b)))
            .collect();
        let skipped = in_layer.iter().filter(|p| p.is_none()).count();
        let count = |kind: Interpolation| in_layer.iter().flatten().filter(|(_, k)| *k == kind).count();
        let (linear, gaps, at_corners) =
            (count(Interpolation::Line), count(Interpolation::Gap), count(Interpolation::Corner));
        let thin_gaps = thin.iter().flatten().count();
        let pixels = in_layer.into_iter().flatten().map(|(p, _)| p).chain(thin.into_iter().flatten()).collect();
        Self { pixels, skipped, linear, gaps, thin_gaps, corners: at_corners }
    }

    /// The layer of `kernel` on `domain` over `frame`: its width is one pixel of the kernel's
    /// reference grid, or `None` when the kernel does not record one.
    pub fn of_kernel(kernel: &Mixture, domain: &Domain, frame: &Frame, interior: &[bool]) -> Option<Self> {
        let reference = kernel.meta.get("provenance")?.get("reference")?;
        let (w, h) = (reference.get("width")?.as_u64()?, reference.get("height")?.as_u64()?);
        let width = layer_width(domain.bbox(), u32::try_from(w).ok()?, u32::try_from(h).ok()?);
        (width.is_finite() && width > 0.0).then(|| Self::new(domain, frame, interior, width))
    }

    /// Corrected pixels.
    pub fn len(&self) -> usize {
        self.pixels.len()
    }

    /// Whether the layer corrects no pixel.
    pub fn is_empty(&self) -> bool {
        self.pixels.is_empty()
    }

    /// The flat indices of the corrected pixels.
    pub fn corrected_pixels(&self) -> impl Iterator<Item = usize> + '_ {
        self.pixels.iter().map(|p| p.pixel as usize)
    }

    /// Layer pixels left as the kernel gives them (module docs).
    pub fn skipped(&self) -> usize {
        self.skipped
    }

    /// Corrected pixels whose second probe was unusable, so u is the line through `g(z*)` and
    /// the first probe (module docs).
    pub fn linear(&self) -> usize {
        self.linear
    }

    /// Corrected pixels in a gap narrower than the first probe's distance, so u is the line
    /// between g at the two walls (module docs).
    pub fn gaps(&self) -> usize {
        self.gaps
    }

    /// Corrected pixels beyond the layer's width in a gap narrower than [`THIN_GAP_WIDTHS`]
    /// reference pixels, so u is the line between g at the two walls (module docs).
    pub fn thin_gaps(&self) -> usize {
        self.thin_gaps
    }

    /// Corrected pixels near a convex corner, so u is the corner rule from g on the corner's
    /// two edges (module docs).
    pub fn corners(&self) -> usize {
        self.corners
    }

    /// Replaces the layer's pixels of the one-channel `image` (a solve of the boundary values
    /// `g(z)`) by their normal interpolation. Every tap lies outside the layer, so the order of
    /// the pixels does not matter.
    pub fn apply(&self, image: &mut Image, g: &(impl Fn(f64) -> f64 + Sync)) {
        let corrected: Vec<f32> = self
            .pixels
            .par_iter()
            .map(|p| {
                let taps = p.taps.iter().filter(|&&(_, w)| w != 0.0);
                let far: f64 = taps.map(|&(k, w)| w * f64::from(image.data[k as usize])).sum();
                let near: f64 = p.values.iter().filter(|&&(_, w)| w != 0.0).map(|&(z, w)| w * g(z)).sum();
                (near + far) as f32
            })
            .collect();
        for (p, v) in self.pixels.iter().zip(corrected) {
            image.data[p.pixel as usize] = v;
        }
    }
}

/// The Lagrange weights of the nodes `t` at `x`: `Π_{j≠k} (x − t_j)/(t_k − t_j)`.
fn lagrange_weights(x: f64, t: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|k| (0..3).filter(|&j| j != k).map(|j| (x - t[j]) / (t[k] - t[j])).product())
}

/// The four pixels around `p` and their bilinear weights, or `None` when `p` is not between
/// four pixel centres of `frame`.
fn bilinear_taps(frame: &Frame, p: [f64; 2]) -> Option<[(u32, f64); 4]> {
    let [cx, cy] = frame.to_pixel(p);
    let (i, j) = (cx.floor(), cy.floor());
    if i < 0.0 || j < 0.0 || i + 1.0 >= f64::from(frame.width) || j + 1.0 >= f64::from(frame.height) {
        return None;
    }
    let (a, b) = (cx - i, cy - j);
    let (i, j) = (i as u32, j as u32);
    let at = |di: u32, dj: u32| (j + dj) * frame.width + i + di;
    Some([(at(0, 0), (1.0 - a) * (1.0 - b)), (at(1, 0), a * (1.0 - b)), (at(0, 1), (1.0 - a) * b), (at(1, 1), a * b)])
}
