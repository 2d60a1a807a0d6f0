//! What a render is asked to do: the public options ([`RenderOptions`], [`Backend`], [`Tuning`],
//! [`PatchMask`]) and the checked request both backends run ([`Job`]). It sits below both
//! [`crate::render`] (which picks a backend) and [`crate::gpu`] (which runs one), so neither
//! imports the other's internals.

use crate::budget::{self, Truncation};
use crate::cpu::{self, SimdLevel};
use crate::cutoff::{Cutoff, DEFAULT_TOLERANCE};
use crate::lobe::{self, Prepared};
use gilo_core::{GiloError, Mixture, Result};
use gilo_image::{Filter, Frame, MaskImage};
use std::str::FromStr;

/// Which implementation runs a render.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Backend {
    /// A hardware GPU when there is one; otherwise (no adapter, or only a software adapter such
    /// as llvmpipe, which is slower than the CPU path) the CPU path, with a warning.
    #[default]
    Auto,
    /// The wgpu pipeline on whatever adapter exists (llvmpipe included); an error without one.
    Gpu,
    /// The CPU rayon path.
    Cpu,
}

impl FromStr for Backend {
    type Err = GiloError;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "auto" => Ok(Backend::Auto),
            "gpu" => Ok(Backend::Gpu),
            "cpu" => Ok(Backend::Cpu),
            other => Err(GiloError::InvalidArgument(format!("unknown backend '{other}' (expected auto, gpu or cpu)"))),
        }
    }
}

impl std::fmt::Display for Backend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Backend::Auto => "auto",
            Backend::Gpu => "gpu",
            Backend::Cpu => "cpu",
        })
    }
}

/// Memory and instruction-set knobs (defaults suit real use; tests shrink them to force
/// chunking).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tuning {
    /// Most (tile, lobe) pairs binned at once (both backends).
    pub max_pairs: u64,
    /// Cap on any one GPU storage binding, bytes (never above 128 MiB or the device limit).
    pub max_binding_bytes: Option<u64>,
    /// CPU instruction set; `None` picks the widest available.
    pub simd: Option<SimdLevel>,
}

impl Default for Tuning {
    fn default() -> Self {
        Self { max_pairs: cpu::DEFAULT_MAX_PAIRS, max_binding_bytes: None, simd: None }
    }
}

/// A lobe id with this bit set is a set of bits, not a patch: it adds at every pixel whose id
/// shares one of its other bits, `(pixel & id & !ANY_BIT) ≠ 0` (so one lobe may reach several
/// kinds of pixel, as a Poisson kernel lobe of one face of a slit reaches all of the interior
/// but the far face's band). Ids without it add where the pixel's id equals theirs.
pub const ANY_BIT: u32 = 1 << 31;

/// Whether a lobe of id `id` adds at a pixel of mask value `pixel` (see [`PatchMask`], [`ANY_BIT`]).
#[inline(always)]
pub fn mask_admits(pixel: u32, id: u32) -> bool {
    if id & ANY_BIT != 0 { pixel & id & !ANY_BIT != 0 } else { pixel == id }
}

/// A patch mask: the id image and one patch id per lobe.
#[derive(Debug, Clone, PartialEq)]
pub struct PatchMask {
    /// W×H ids; a lobe adds at a pixel only where the id equals its own, or, for an id with
    /// [`ANY_BIT`] set, where they share a bit ([`mask_admits`]).
    pub mask: MaskImage,
    /// One id per lobe of the mixture.
    pub patch_ids: Vec<u32>,
}

/// Everything a render needs besides the mixture.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderOptions {
    /// Image width W.
    pub width: u32,
    /// Image height H.
    pub height: u32,
    /// World domain `[x0, y0, x1, y1]`; row 0 samples `y = y0 + ½hy`.
    pub domain: [f64; 4],
    /// Which implementation.
    pub backend: Backend,
    /// Point or pixel filter.
    pub filter: Filter,
    /// Relative mass tolerance τ of the per-lobe cutoff (see [`crate::cutoff`]).
    pub tolerance: f64,
    /// A global relative L1 budget ε that replaces `tolerance` when set: per channel
    /// `∫|f − f_ε| ≤ ε Σ_k|w_kc|`, with light, wide lobes cut harder or dropped (see
    /// [`crate::budget`]). For renders only: [`crate::render::render_backward`] refuses it.
    pub budget: Option<f64>,
    /// Optional patch mask.
    pub mask: Option<PatchMask>,
    /// Chunking and SIMD knobs.
    pub tuning: Tuning,
}

impl RenderOptions {
    /// W×H over `domain` with the defaults: auto backend, point filter, τ = 1e-4, no budget,
    /// no mask.
    pub fn new(width: u32, height: u32, domain: [f64; 4]) -> Self {
        Self {
            width,
            height,
            domain,
            backend: Backend::Auto,
            filter: Filter::Point,
            tolerance: DEFAULT_TOLERANCE,
            budget: None,
            mask: None,
            tuning: Tuning::default(),
        }
    }

    /// The pixel grid.
    pub fn frame(&self) -> Result<Frame> {
        Frame::new(self.width, self.height, self.domain)
    }

    /// How `mixture`'s lobes are truncated under these options: the budget's per-lobe cutoffs
    /// when `budget` is set, else the uniform cutoff of `tolerance`.
    pub fn truncation(&self, mixture: &Mixture) -> Result<Truncation> {
        match self.budget {
            Some(eps) => budget::allocate(mixture, &self.frame()?, self.filter, eps),
            None => Cutoff::from_tolerance(self.tolerance).map(Truncation::Uniform),
        }
    }
}

/// A checked render request (shared by both backends).
#[derive(Debug, Clone)]
pub(crate) struct Job<'a> {
    pub mixture: &'a Mixture,
    pub frame: Frame,
    pub filter: Filter,
    pub truncation: Truncation,
    pub mask: Option<&'a PatchMask>,
    pub tuning: Tuning,
}

impl<'a> Job<'a> {
    pub(crate) fn new(mixture: &'a Mixture, opts: &'a RenderOptions) -> Result<Self> {
        let frame = opts.frame()?;
        lobe::check_mixture(mixture, opts.mask.as_ref().map(|m| m.patch_ids.as_slice()))?;
        let truncation = opts.truncation(mixture)?;
        if let Some(m) = &opts.mask {
            if (m.mask.width, m.mask.height) != (opts.width, opts.height) {
                return Err(GiloError::Dimension(format!(
                    "mask is {}x{} but the image is {}x{}",
                    m.mask.width, m.mask.height, opts.width, opts.height
                )));
            }
            if m.mask.ids.len() != frame.pixels() {
                return Err(GiloError::Dimension("mask has the wrong number of ids".into()));
            }
        }
        Ok(Self { mixture, frame, filter: opts.filter, truncation, mask: opts.mask.as_ref(), tuning: opts.tuning })
    }

    /// The lobes prepared for `frame` (the whole image or a band of it).
    pub fn prepare(&self, frame: &Frame) -> Result<Prepared> {
        lobe::prepare(self.mixture, frame, self.filter, &self.truncation, self.mask.map(|m| m.patch_ids.as_slice()))
    }

    /// The mask ids of rows `r0..r1`, if there is a mask.
    pub fn mask_rows(&self, r0: u32, r1: u32) -> Option<&'a [u32]> {
        let w = self.frame.width as usize;
        self.mask.map(|m| &m.mask.ids[r0 as usize * w..r1 as usize * w])
    }

    pub(crate) fn simd(&self) -> SimdLevel {
        let top = SimdLevel::detect();
        self.tuning.simd.map_or(top, |s| s.min(top))
    }
}
