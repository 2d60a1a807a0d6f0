//! The WoS run that makes a reference, whole or one [`Shard`] of its pixels.
//!
//! Each pixel's walks draw from the pixel's own stream and its densities depend on nothing
//! else, so part `K/N` holds exactly the values an unsharded run gives its pixels, and merging
//! the `N` parts ([`gilo_core::io::merge_references`]) rebuilds the unsharded file bit for bit.

use super::{ReferenceVolume, WosProvenance, file::KIND};
use crate::domain::Domain;
use crate::wos::{PixelRun, WosOptions, run_pixels};
use gilo_core::io::{ReferenceSet, Shard, SliceLayout};
use gilo_core::{GiloError, Result};

/// What a reference run computes: a W×H grid over the domain's bbox, B bins of `z`, N walks
/// per interior pixel from streams seeded by `seed`, and the walk parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceSpec {
    /// Width W.
    pub width: u32,
    /// Height H.
    pub height: u32,
    /// Bins B of `z`.
    pub z_bins: usize,
    /// Walks per interior pixel N.
    pub walks: u32,
    /// Seed.
    pub seed: u64,
    /// Walk parameters.
    pub options: WosOptions,
}

/// The z bins a reference of `width × height` pixels over `domain`'s bbox takes by default: the
/// smallest power of two, at least 128, whose bins span at most the domain's mean half-thickness
/// `A/L` of boundary arc (`L/B ≤ A/L`, so `B ≥ L²/A`; `A` the interior's area, `L` the boundary
/// length, both faces of a slit counted), with two caps above the floor: one bin per pixel of
/// arc (`B ≤ L/h`, `h` the larger pixel side, rounded up to a power of two), past which bins
/// only add noise, and [`MAX_DEFAULT_FLOATS`] values in the whole reference. Then it doubles,
/// past the first cap but not the second, until every curve's span holds two bin centres, so
/// that a short curve (a small hole) has slices of its own ([`SpanBins::new`] refuses a curve
/// with none).
///
/// Near the boundary the harmonic measure of a pixel at distance `d` spans about `d` of arc, so
/// bins blur the kernel over a rim band of about a bin's arc, `L/B` wide and `L²/B` in area. On a
/// thin domain that band is most of it. The star (eight thin arms) has `L²/A = 171`; with 128
/// bins its shipped kernel read 2.9% on Re (x+iy)³ at 128² (1200 lobes, exact harmonic
/// solutions), nearly all of it within 0.05 of the boundary, and with 256 bins 1.6% (512: 1.9%,
/// their counts noisier). The disk (`L²/A = 4π`), occluder (28) and open-curve (28) keep 128:
/// with 256 the occluder read 1.7% against 1.3%, the disk 0.41–1.5% against 0.35–1.3% on its
/// closed-form cases, and the open curve 1.7% against 1.8% but worse on its WoS cases (3.9%
/// against 3.5% on a narrow spike).
pub fn default_z_bins(domain: &Domain, width: u32, height: u32) -> Result<usize> {
    let [hx, hy] = domain.grid(width, height)?.pixel_size();
    let length = domain.total_length();
    let pow2 = |x: f64| (x.ceil().clamp(1.0, 1e9) as usize).next_power_of_two();
    let memory = MAX_DEFAULT_FLOATS / (width as usize * height as usize).max(1);
    let cap = pow2(length / hx.max(hy)).min(prev_pow2(memory)).max(MIN_Z_BINS);
    let area = domain.area();
    let wanted = if area > 0.0 { pow2(length * length / area) } else { MIN_Z_BINS };
    // A curve needs bins of its own to get slices in the fit: that count passes the per-pixel
    // cap (a hole under a pixel of arc still has harmonic measure), not the memory one.
    let shortest = domain.z_spans().iter().map(|s| s.period()).fold(1.0, f64::min);
    let per_curve = pow2(MIN_BINS_PER_SPAN / shortest).min(prev_pow2(memory));
    let bins = wanted.clamp(MIN_Z_BINS, cap);
    if per_curve > bins {
        tracing::warn!(
            shortest_span = shortest,
            "a curve spans {shortest:.2e} of z: the z bins are raised from {bins} to {per_curve} so that it has bins \
             of its own, and the fit draws more slices a step with them"
        );
    }
    Ok(bins.max(per_curve))
}

/// The fewest bin centres [`default_z_bins`] gives the span of each curve.
const MIN_BINS_PER_SPAN: f64 = 2.0;

/// The fewest z bins [`default_z_bins`] gives.
const MIN_Z_BINS: usize = 128;

/// The most values (`W·H·B`, 1 GiB of f32) a reference of [`default_z_bins`] holds, unless the
/// 128-bin floor alone needs more.
pub const MAX_DEFAULT_FLOATS: usize = 1 << 28;

/// The largest power of two `≤ n` (1 for `n = 0`).
fn prev_pow2(n: usize) -> usize {
    if n == 0 { 1 } else { 1 << (usize::BITS - 1 - n.leading_zeros()) }
}

/// [`harmonic_measure_with`] with [`WosOptions::for_domain`].
pub fn harmonic_measure(
    domain: &Domain,
    width: u32,
    height: u32,
    z_bins: usize,
    walks_per_pixel: u32,
    seed: u64,
) -> Result<ReferenceVolume> {
    harmonic_measure_with(domain, width, height, z_bins, walks_per_pixel, seed, &WosOptions::for_domain(domain))
}

/// The Poisson kernel on the W×H grid over the domain's bbox, binned in `z`.
///
/// For interior pixel `x` and bin `b` (`z ∈ [b/B, (b+1)/B)`), the density is
/// `P_b(x) = n_b(x) / (N·Δz)` with `n_b` the number of the `N` walks that exit in bin `b` and
/// `Δz = 1/B`, so `Σ_b P_b Δz = 1` and `u(x) ≈ Σ_b P_b(x) g(z_b) Δz`. A bin that straddles the
/// end of a curve's span belongs to the span of its centre `z_b` (as its slice does in the fit):
/// it counts only the walks that exit on that span, over the width `Δz_b` it has there, so that
/// `P_b` is that curve's density, not a blend with the next curve's over the whole bin (the open
/// curve's first bin of the slit, 0.61 of it on the slit, read the density by the left tip 39%
/// low; the occluder's first bin of the wall, 0.78 on it, 22% low). The other span's sliver of the bin is left out. With the `Pixel`
/// footprint the walks start uniformly over the pixel box ∩ Ω, so `P_b` is the pixel's average
/// density. Capped walks count at their nearest boundary point. Exterior pixels are 0.
pub fn harmonic_measure_with(
    domain: &Domain,
    width: u32,
    height: u32,
    z_bins: usize,
    walks_per_pixel: u32,
    seed: u64,
    opts: &WosOptions,
) -> Result<ReferenceVolume> {
    let spec = ReferenceSpec { width, height, z_bins, walks: walks_per_pixel, seed, options: *opts };
    let whole = harmonic_measure_part(domain, &spec, Shard::WHOLE)?;
    ReferenceVolume::from_set(ReferenceSet { shard: None, ..whole })
}

/// Part `shard` of the reference of [`harmonic_measure_with`]: the densities and mask of the
/// pixels [`Shard::units`] owns, with their counts, as a part for
/// [`merge_references`](gilo_core::io::merge_references).
pub fn harmonic_measure_part(
    domain: &Domain,
    spec: &ReferenceSpec,
    shard: Shard,
) -> Result<ReferenceSet<WosProvenance>> {
    let z_bins = spec.z_bins;
    if z_bins == 0 {
        return Err(GiloError::InvalidArgument("z_bins must be at least 1".into()));
    }
    let grid = domain.grid(spec.width, spec.height)?;
    let bins = SpanBins::new(&domain.z_spans(), z_bins)?;
    let run = PixelRun { domain, grid: &grid, shard, walks: spec.walks, seed: spec.seed, opts: &spec.options };
    let (hist, stats) = run_pixels(
        &run,
        || vec![0u32; z_bins],
        |h: &mut Vec<u32>, z| {
            if let Some(b) = bins.bin(z) {
                h[b] += 1;
            }
        },
    )?;
    tracing::info!(%shard, seconds = stats.seconds, walks_per_s = stats.walks_per_second(), "WoS reference computed");

    let n = hist.len();
    let mut values = vec![0f32; z_bins * n];
    let mut mask = vec![0f32; n];
    for (t, h) in hist.iter().enumerate() {
        if let Some(h) = h {
            mask[t] = 1.0;
            for (b, &count) in h.iter().enumerate() {
                values[b * n + t] = bins.density(b, count, spec.walks) as f32;
            }
        }
    }
    Ok(ReferenceSet {
        kind: KIND.into(),
        layout: SliceLayout { slices: z_bins, height: spec.height as usize, width: spec.width as usize, channels: 1 },
        shard: Some(shard),
        values,
        mask: Some(mask),
        counts: stats.counts.to_map(),
        provenance: WosProvenance {
            domain: Some(domain.to_json()),
            bbox: grid.bbox(),
            walks: spec.walks,
            z_spans: domain.z_spans(),
            seed: spec.seed,
            options: spec.options,
        },
    })
}

/// The z bins of a reference over the boundary's spans: bin `b` covers `[b/B, (b+1)/B)` of the
/// span of its centre, and only that part (see [`harmonic_measure_with`]).
#[derive(Debug, Clone)]
pub struct SpanBins {
    spans: Vec<crate::domain::ZSpan>,
    /// The span of each bin's centre.
    span_of_bin: Vec<usize>,
    /// The fraction of each bin inside the span of its centre (1 but where a span ends inside it).
    width_fractions: Vec<f64>,
}

impl SpanBins {
    /// `z_bins` bins over `spans` (sorted, covering `[0, 1)`). Fails when a span holds no bin's
    /// centre: that curve would have no slice of its own in the fit, and its exits would be
    /// dropped.
    pub fn new(spans: &[crate::domain::ZSpan], z_bins: usize) -> Result<Self> {
        let b = z_bins as f64;
        let span_of_bin: Vec<usize> =
            (0..z_bins).map(|k| crate::domain::span_of(spans, (k as f64 + 0.5) / b)).collect();
        if let Some((c, span)) = spans.iter().enumerate().find(|(c, _)| !span_of_bin.contains(c)) {
            return Err(GiloError::InvalidArgument(format!(
                "curve {c} (counting from 0 in the domain's order) spans {:.3e} of z, under one of the {z_bins} \
                 z bins, so it would get no slice of the fit: use at least {} z bins",
                span.period(),
                ((2.0 / span.period()).ceil() as usize).next_power_of_two()
            )));
        }
        let width_fractions = span_of_bin
            .iter()
            .enumerate()
            .map(|(k, &c)| {
                let (lo, hi) = (k as f64 / b, (k + 1) as f64 / b);
                let inside = hi.min(spans[c].hi) - lo.max(spans[c].lo);
                if lo >= spans[c].lo && hi <= spans[c].hi { 1.0 } else { (inside * b).clamp(0.0, 1.0) }
            })
            .collect();
        Ok(Self { spans: spans.to_vec(), span_of_bin, width_fractions })
    }

    /// The bin of an exit at `z` in `[0, 1)`, or `None` when `z` lies on another span than its
    /// bin's centre.
    pub fn bin(&self, z: f64) -> Option<usize> {
        let k = ((z * self.span_of_bin.len() as f64) as usize).min(self.span_of_bin.len() - 1);
        (self.width_fractions[k] == 1.0 || crate::domain::span_of(&self.spans, z) == self.span_of_bin[k]).then_some(k)
    }

    /// Whether bin `b` lies wholly inside one span (else it straddles a span's end).
    pub fn is_whole(&self, b: usize) -> bool {
        self.width_fractions[b] == 1.0
    }

    /// The density of `count` of `walks` exits in bin `b`: `count / (walks · Δz_b)`, `Δz_b` the
    /// bin's width on its span.
    pub fn density(&self, b: usize, count: u32, walks: u32) -> f64 {
        let scale = self.span_of_bin.len() as f64 / f64::from(walks);
        let f = self.width_fractions[b];
        f64::from(count) * if f < 1.0 { scale / f } else { scale }
    }
}
