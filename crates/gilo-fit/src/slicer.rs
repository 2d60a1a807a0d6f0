//! The slicer interface: "give me the reference slice at this conditioning coordinate".
//!
//! Any reference plugs in through [`Slicer`]: an image, a volume of slices, and later Walk on
//! Spheres and ray-traced transport. A slicer owns a finite set of slices (index `0..count`), each
//! a [`SliceSpec`] (how to slice the N-d mixture), a reference image over a rectangular domain of
//! the kept coordinates, and an optional mask.

use crate::slice::{Folding, SliceSpec, ZSpan, span_of, spans_cover_unit};
use gilo_core::{GiloError, Result};
use gilo_image::Filter;
use gilo_image::Image;
use std::sync::Arc;

/// One reference slice.
#[derive(Debug, Clone)]
pub struct Slice {
    /// How the N-d mixture is sliced to the two image axes.
    pub spec: SliceSpec,
    /// The reference image (linear values).
    pub reference: Image,
    /// Optional per-pixel mask (0 = ignore), W×H.
    pub mask: Option<Vec<f32>>,
    /// World rectangle `[x0, y0, x1, y1]` of the kept coordinates (render convention).
    pub domain: [f64; 4],
    /// How the reference pixels were sampled, and so how the fit renders: `Pixel` for pixel
    /// averages (images; lobes narrower than a pixel must not alias into spikes), `Point` for
    /// values at pixel centres (a Walk-on-Spheres estimate per pixel).
    pub filter: Filter,
    /// An optional render mask whose lobe ids follow the lobes' own coordinates (a Poisson
    /// kernel's faces of a slit); the fit renders through it as the solve will.
    pub lobe_mask: Option<Arc<LobeMask>>,
}

/// A render mask for the sliced lobes of an N-d mixture: the pixel ids of a
/// [`PatchMask`](gilo_raster::PatchMask), and each lobe's id read from its source lobe's mean on
/// one coordinate (taken modulo 1): the id of the first interval `[lo, hi)` holding it, else
/// `other`. So lobes keep their id through a slice, and a solve that applies the same rule to
/// the same mixture renders as the fit did.
#[derive(Debug, Clone, PartialEq)]
pub struct LobeMask {
    /// W×H pixel ids of the slice's image.
    pub pixels: Vec<u32>,
    /// The coordinate of the N-d mixture whose mean picks the id.
    pub axis: usize,
    /// `(lo, hi, id)`, tried in order.
    pub intervals: Vec<(f64, f64, u32)>,
    /// The id of a lobe in no interval.
    pub other: u32,
}

impl LobeMask {
    /// The id of a lobe whose mean on [`LobeMask::axis`] is `coordinate`.
    pub fn id_of(&self, coordinate: f64) -> u32 {
        let c = coordinate.rem_euclid(1.0);
        self.intervals.iter().find(|&&(lo, hi, _)| lo <= c && c < hi).map_or(self.other, |&(_, _, id)| id)
    }
}

/// A source of reference slices for fitting an N-d mixture.
pub trait Slicer: Sync {
    /// Dimension of the mixture being fitted.
    fn dim(&self) -> usize;
    /// Weight channels (the reference images' channel count).
    fn channels(&self) -> usize;
    /// Number of distinct slices.
    fn count(&self) -> usize;
    /// Slice `index` (in `0..count`).
    fn slice(&self, index: usize) -> Result<Slice>;
    /// The world box of every coordinate, `[lo, hi]` per axis, for initialisation.
    fn bounds(&self) -> Vec<[f64; 2]>;
    /// How many kinds of slice there are (slices of one kind condition on the same axes, e.g.
    /// PRT's direction and vertex slices); [`SliceChoice::AlternateKinds`](crate::fit::SliceChoice)
    /// draws them in turn. One kind by default.
    fn kinds(&self) -> usize {
        1
    }
    /// The kind of slice `index`, in `0..kinds()`.
    fn kind(&self, _index: usize) -> usize {
        0
    }
    /// Whether the fitter may prepare every slice once and keep it (the default), or must make
    /// each slice when it is drawn, holding none: for slicers whose slices do not fit in memory
    /// together (a 20k-vertex mesh at R = 64 is 80M floats per channel).
    fn keep_prepared(&self) -> bool {
        true
    }
    /// Called after each optimiser step with a lobe's mean before the step (`before`) and after
    /// it (`mean`): a slicer whose slices see lobes through periodic images may move `mean` by
    /// a period, leaving every slice as it was, so that the lobe stays in the cell it was in.
    /// Nothing by default.
    fn wrap_mean(&self, _before: &[f64], _mean: &mut [f64]) {}
}

/// A single 2D image over a world rectangle (default `[0, 1]²`): fitting a 2D mixture directly
/// (the slice is the identity).
pub struct ImageSlicer {
    image: Image,
    domain: [f64; 4],
    filter: Filter,
    folding: Option<Folding>,
}

impl ImageSlicer {
    /// Wraps an image over `[0, 1]²`, pixel-averaged.
    pub fn new(image: Image) -> Result<Self> {
        if image.width == 0 || image.height == 0 {
            return Err(GiloError::InvalidArgument("the image is empty".into()));
        }
        Ok(Self { image, domain: [0.0, 0.0, 1.0, 1.0], filter: Filter::Pixel, folding: None })
    }

    /// The same image with its domain's edges glued by `folding` (see [`SliceSpec::folded`]):
    /// every lobe is rendered with its images.
    pub fn with_folding(mut self, folding: Folding) -> Result<Self> {
        SliceSpec::marginal(2, &[0, 1])?.folded(folding.clone())?;
        self.folding = Some(folding);
        Ok(self)
    }

    /// The same image over the world rectangle `[x0, y0, x1, y1]` (render convention).
    pub fn with_domain(mut self, domain: [f64; 4]) -> Result<Self> {
        self.domain = checked_domain(domain)?;
        Ok(self)
    }

    /// The same image with pixels sampled by `filter` (default `Pixel`: pixel averages).
    pub fn with_filter(mut self, filter: Filter) -> Self {
        self.filter = filter;
        self
    }
}

impl Slicer for ImageSlicer {
    fn dim(&self) -> usize {
        2
    }
    fn channels(&self) -> usize {
        self.image.channels
    }
    fn count(&self) -> usize {
        1
    }
    fn slice(&self, _index: usize) -> Result<Slice> {
        let spec = SliceSpec::marginal(2, &[0, 1])?;
        Ok(Slice {
            spec: match &self.folding {
                Some(folding) => spec.folded(folding.clone())?,
                None => spec,
            },
            reference: self.image.clone(),
            mask: None,
            domain: self.domain,
            filter: self.filter,
            lobe_mask: None,
        })
    }
    fn bounds(&self) -> Vec<[f64; 2]> {
        let [x0, y0, x1, y1] = self.domain;
        vec![[x0, x1], [y0, y1]]
    }
}

/// Checks a world rectangle `[x0, y0, x1, y1]`: finite, with `x1 > x0` and `y1 > y0`.
fn checked_domain(domain: [f64; 4]) -> Result<[f64; 4]> {
    let [x0, y0, x1, y1] = domain;
    if !(domain.iter().all(|v| v.is_finite()) && x1 > x0 && y1 > y0) {
        return Err(GiloError::InvalidArgument(format!("bad slice domain {domain:?}")));
    }
    Ok(domain)
}

/// A stack of K 2D images over a world rectangle (default `[0, 1]²`); slice k sits at
/// `z = (k + ½)/K` and is fitted through conditioning the 3D mixture at that z (MATH.md §3).
/// This is the Poisson kernel's path. With z split into spans (one per boundary curve), the
/// slice at z sees only the lobes of z's span, and on a closed span their images at `z ± (hi −
/// lo)` too (a single closed curve: the period-1 extension); see [`SliceSpec::within`].
pub struct VolumeSlicer {
    slices: Vec<Image>,
    masks: Option<Vec<Vec<f32>>>,
    domain: [f64; 4],
    spans: Vec<ZSpan>,
    filter: Filter,
    lobe_mask: Option<Arc<LobeMask>>,
}

impl VolumeSlicer {
    /// Wraps a stack of same-sized images, with optional per-slice masks.
    pub fn new(slices: Vec<Image>, masks: Option<Vec<Vec<f32>>>) -> Result<Self> {
        let first = slices.first().ok_or_else(|| GiloError::InvalidArgument("the volume has no slices".into()))?;
        let shape = (first.width, first.height, first.channels);
        if let Some(bad) = slices.iter().position(|s| (s.width, s.height, s.channels) != shape) {
            return Err(GiloError::Dimension(format!("slice {bad} differs in size or channels from slice 0")));
        }
        if let Some(m) = &masks
            && (m.len() != slices.len() || m.iter().any(|v| v.len() != (shape.0 * shape.1) as usize))
        {
            return Err(GiloError::Dimension("one W×H mask per slice is required".into()));
        }
        Ok(Self {
            slices,
            masks,
            domain: [0.0, 0.0, 1.0, 1.0],
            spans: Vec::new(),
            filter: Filter::Pixel,
            lobe_mask: None,
        })
    }

    /// The same stack over the world rectangle `[x0, y0, x1, y1]` (render convention).
    pub fn with_domain(mut self, domain: [f64; 4]) -> Result<Self> {
        self.domain = checked_domain(domain)?;
        Ok(self)
    }

    /// The same stack with z periodic (period 1: one closed span) or not (no spans).
    pub fn with_periodic_z(mut self, periodic: bool) -> Self {
        self.spans = if periodic { vec![ZSpan::WHOLE_CLOSED] } else { Vec::new() };
        self
    }

    /// The same stack with z split into `spans` (sorted, covering `[0, 1)`; empty: no split).
    pub fn with_z_spans(mut self, spans: Vec<ZSpan>) -> Result<Self> {
        if !(spans.is_empty() || spans_cover_unit(&spans)) {
            return Err(GiloError::InvalidArgument(format!("z spans must tile [0, 1) in order, got {spans:?}")));
        }
        self.spans = spans;
        Ok(self)
    }

    /// The same stack with pixels sampled by `filter` (default `Pixel`: pixel averages).
    pub fn with_filter(mut self, filter: Filter) -> Self {
        self.filter = filter;
        self
    }

    /// The same stack rendered through `mask` (its pixels one W×H image, its axis z).
    pub fn with_lobe_mask(mut self, mask: LobeMask) -> Result<Self> {
        let pixels = (self.slices[0].width * self.slices[0].height) as usize;
        if mask.pixels.len() != pixels || mask.axis != 2 {
            return Err(GiloError::Dimension(format!(
                "a lobe mask of {} pixels on axis {} for {pixels}-pixel slices of a 3D mixture (axis 2)",
                mask.pixels.len(),
                mask.axis
            )));
        }
        self.lobe_mask = Some(Arc::new(mask));
        Ok(self)
    }

    /// The z coordinate of slice `k`.
    pub fn z(&self, k: usize) -> f64 {
        (k as f64 + 0.5) / self.slices.len() as f64
    }
}

impl Slicer for VolumeSlicer {
    fn dim(&self) -> usize {
        3
    }
    fn channels(&self) -> usize {
        self.slices[0].channels
    }
    fn count(&self) -> usize {
        self.slices.len()
    }
    fn slice(&self, index: usize) -> Result<Slice> {
        let reference = self
            .slices
            .get(index)
            .ok_or_else(|| GiloError::InvalidArgument(format!("slice {index} of {}", self.slices.len())))?
            .clone();
        let z = self.z(index);
        let spec = SliceSpec::condition(3, &[2], &[z])?;
        Ok(Slice {
            spec: if self.spans.is_empty() { spec } else { spec.within(self.spans[span_of(&self.spans, z)])? },
            reference,
            mask: self.masks.as_ref().map(|m| m[index].clone()),
            domain: self.domain,
            filter: self.filter,
            lobe_mask: self.lobe_mask.clone(),
        })
    }
    fn bounds(&self) -> Vec<[f64; 2]> {
        let [x0, y0, x1, y1] = self.domain;
        vec![[x0, x1], [y0, y1], [0.0, 1.0]]
    }
    /// A lobe stays in the span it was in: a span's slices take each lobe's z modulo 1, so a lobe
    /// stepping past its span's end would otherwise join the next span (another curve) and leave
    /// its own, where its mass then goes missing. Stepping into another span from a closed one,
    /// it comes back by its span's period, which its slices do not see (they hold its images at
    /// `z ± (hi − lo)`); from an open span it stays at the end. A lobe that stays in its span is
    /// left as it is (so a domain of one curve fits as before, to the bit).
    fn wrap_mean(&self, before: &[f64], mean: &mut [f64]) {
        let own = span_of(&self.spans, before[2]);
        if self.spans.is_empty() || span_of(&self.spans, mean[2]) == own {
            return;
        }
        let span = self.spans[own];
        let reduced = mean[2] - (before[2] - before[2].rem_euclid(1.0));
        mean[2] = if span.closed {
            span.lo + (reduced - span.lo).rem_euclid(span.period())
        } else {
            reduced.clamp(span.lo, span.hi - f64::EPSILON)
        };
    }
}
