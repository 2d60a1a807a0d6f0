//! Seeded initialisation of a mixture from its reference slices.
//!
//! Each lobe picks a slice uniformly and a pixel by importance, with probability proportional to
//! `t(|value|)` (mean over channels) plus a 10% uniform floor, so bright features such as a sun get
//! lobes from the start. It is centred on that pixel, isotropic in the image axes with
//! `σ = ½ √(area / (N π))` (at least one pixel), and given the slice spacing along the
//! conditioned axes: n slices of one kind conditioned on f axes are spaced `range / n^(1/f)`
//! (with several slice kinds, at least `range / N^(1/d)` for N lobes in d dimensions). Its weight is the reference's own mass under a lobe of that size: the mean
//! of the linear values over the `±σ` window around the pixel times `2π σx σy`. That keeps the
//! energy right where a few pixels are very bright: a sun seeded by a wide lobe gets the sun's
//! energy, not its peak value spread over the whole lobe.
//!
//! Peak seeding: when a slice's brightest pixel exceeds [`PEAK_RATIO`] times the slice's mean
//! luminance (an energy outlier such as a sun), the first lobe seeded from that slice is a compact
//! half-pixel lobe there holding the mass of its 3×3 window, so the outlier survives as a compact
//! lobe instead of being left to a wide lobe the optimiser must shrink.

use crate::slicer::Slicer;
use crate::tone::Tone;
use gilo_core::synthetic::Rng;
use gilo_core::{GiloError, Mixture, Result};
use std::collections::HashMap;

/// Cumulative importance of one slice's pixels.
fn pixel_cdf(values: &[f32], channels: usize, tone: Tone) -> Vec<f64> {
    let imp: Vec<f64> = values
        .chunks_exact(channels)
        .map(|px| px.iter().map(|v| tone.apply(v.abs()) as f64).sum::<f64>() / channels as f64)
        .collect();
    let mean = imp.iter().sum::<f64>() / imp.len().max(1) as f64;
    let floor = 0.1 * mean.max(1e-12);
    let mut acc = 0.0;
    imp.iter()
        .map(|v| {
            acc += v + floor;
            acc
        })
        .collect()
}

/// Brightest-pixel to mean-luminance ratio above which a slice's peak gets a compact seed lobe.
pub const PEAK_RATIO: f64 = 10.0;

/// The brightest pixel of an image if it is an energy outlier (see [`PEAK_RATIO`]).
fn energy_outlier(img: &gilo_image::Image) -> Option<usize> {
    let c = img.channels;
    let lum: Vec<f64> = img.data.chunks_exact(c).map(|p| p.iter().map(|&v| v as f64).sum::<f64>() / c as f64).collect();
    let mean = lum.iter().sum::<f64>() / lum.len().max(1) as f64;
    let (best, peak) =
        lum.iter().enumerate().fold((0, f64::NEG_INFINITY), |b, (i, &v)| if v > b.1 { (i, v) } else { b });
    (mean > 0.0 && peak > PEAK_RATIO * mean).then_some(best)
}

/// `n` initial lobes for `slicer`, deterministic given `rng`.
pub fn initial_mixture(slicer: &dyn Slicer, n: usize, tone: Tone, rng: &mut Rng) -> Result<Mixture> {
    let (d, c) = (slicer.dim(), slicer.channels());
    if n == 0 || slicer.count() == 0 {
        return Err(GiloError::InvalidArgument("initialisation needs ≥ 1 lobe and ≥ 1 slice".into()));
    }
    let bounds = slicer.bounds();
    let mut kind_counts = vec![0usize; slicer.kinds()];
    for k in 0..slicer.count() {
        let kind = slicer.kind(k);
        *kind_counts.get_mut(kind).ok_or_else(|| {
            GiloError::InvalidArgument(format!("slice {k} is of kind {kind} of {}", slicer.kinds()))
        })? += 1;
    }
    let mut cdfs: HashMap<usize, (crate::slicer::Slice, Vec<f64>)> = HashMap::new();
    let mut m = Mixture::new(d, c)?;
    let (mut mean, mut cov) = (vec![0.0; d], vec![0.0; d * d]);
    let mut peaks_seeded = std::collections::HashSet::new();
    for _ in 0..n {
        let k = rng.below(slicer.count());
        let (s, cdf) = match cdfs.entry(k) {
            std::collections::hash_map::Entry::Occupied(e) => &*e.into_mut(),
            std::collections::hash_map::Entry::Vacant(e) => {
                let s = slicer.slice(k)?;
                let cdf = pixel_cdf(&s.reference.data, c, tone);
                &*e.insert((s, cdf))
            }
        };
        let total = cdf.last().copied().unwrap_or(0.0);
        let pick = rng.uniform(0.0, total);
        let (w, h) = (s.reference.width as usize, s.reference.height as usize);
        let [x0, y0, x1, y1] = s.domain;
        let (hx, hy) = ((x1 - x0) / w as f64, (y1 - y0) / h as f64);
        let peak = if peaks_seeded.insert(k) { energy_outlier(&s.reference) } else { None };
        let p = peak.unwrap_or_else(|| cdf.partition_point(|&v| v < pick).min(cdf.len() - 1));
        let (px, py) = (p % w, p / w);
        // Peak seeds are half a pixel along each axis; the others isotropic in world units.
        let (sx, sy) = match peak {
            Some(_) => (0.5 * hx, 0.5 * hy),
            None => {
                let s = (0.5 * ((x1 - x0) * (y1 - y0) / (n as f64 * std::f64::consts::PI)).sqrt()).max(hx.max(hy));
                (s, s)
            }
        };
        mean.fill(0.0);
        cov.fill(0.0);
        let (ax, ay) = (s.spec.keep[0], s.spec.keep[1]);
        let jitter = if peak.is_some() { (0.5, 0.5) } else { (rng.uniform(0.25, 0.75), rng.uniform(0.25, 0.75)) };
        mean[ax] = x0 + (px as f64 + jitter.0) * hx;
        mean[ay] = y0 + (py as f64 + jitter.1) * hy;
        cov[ax * d + ax] = sx * sx;
        cov[ay * d + ay] = sy * sy;
        // The slices of k's kind tile its fixed axes: n of them over f fixed axes are spaced
        // range / n^(1/f) along each. With several kinds (axes fixed by some slices and kept
        // by others), N lobes over the d-dimensional box are also no closer than range / N^(1/d).
        let mut per_axis = (kind_counts[slicer.kind(k)] as f64).powf(1.0 / s.spec.fixed.len().max(1) as f64);
        if slicer.kinds() > 1 {
            per_axis = per_axis.min((n as f64).powf(1.0 / d as f64));
        }
        for (&f, &v) in s.spec.fixed.iter().zip(&s.spec.values) {
            let spacing = (bounds[f][1] - bounds[f][0]) / per_axis;
            mean[f] = v;
            cov[f * d + f] = spacing * spacing;
        }
        // The slice sees w·N(v; μk, Σkk) = w / √(2π spacing²) per fixed axis at its centre.
        let fixed_peak: f64 =
            s.spec.fixed.iter().map(|&f| (2.0 * std::f64::consts::PI * cov[f * d + f]).sqrt()).product();
        let weight: Vec<f64> = if peak.is_some() {
            // The mass of the 3×3 window: Σ v · hx hy.
            window_mean(&s.reference, px, py, 1, 1).iter().map(|&v| v * 9.0 * hx * hy * fixed_peak).collect()
        } else {
            let window = window_mean(&s.reference, px, py, (sx / hx).ceil() as usize, (sy / hy).ceil() as usize);
            window.iter().map(|&v| v * 2.0 * std::f64::consts::PI * sx * sy * fixed_peak).collect()
        };
        m.push(&weight, &mean, &cov)?;
    }
    Ok(m)
}

/// Per-channel mean of the linear values in the `(2rx+1)×(2ry+1)` window around `(px, py)`.
fn window_mean(img: &gilo_image::Image, px: usize, py: usize, rx: usize, ry: usize) -> Vec<f64> {
    let (w, h, c) = (img.width as usize, img.height as usize, img.channels);
    let mut acc = vec![0.0; c];
    let mut count = 0.0;
    for y in py.saturating_sub(ry)..(py + ry + 1).min(h) {
        for x in px.saturating_sub(rx)..(px + rx + 1).min(w) {
            for (a, v) in acc.iter_mut().zip(&img.data[(y * w + x) * c..(y * w + x + 1) * c]) {
                *a += *v as f64;
            }
            count += 1.0;
        }
    }
    acc.iter().map(|a| a / count).collect()
}
