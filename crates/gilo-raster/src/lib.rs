//! gilo-raster: tile-binned additive splatting of 2D Gaussian mixtures, forward and backward.
//!
//! A W×H×C image over a domain gets, at pixel centre `p`,
//! `I(p) = Σ_k w_k N(p; μ_k, Σ_k + F) · s_k(p)` (F: the pixel filter's variance, s: the
//! cutoff taper with a documented error bound, [`cutoff`], per lobe or from one global L1
//! budget, [`budget`]). Two backends share one meaning and
//! the same per-lobe/per-pixel functions ([`lobe`], [`tiles`], [`exp`], mirrored in
//! `shaders/common.wgsl`): the WGSL pipeline on wgpu ([`gpu`]) and a CPU rayon path ([`cpu`]),
//! both running bin (count → prefix sum → emit → per-tile sort) then a per-tile gather in
//! lobe-index order. The backward pass ([`grad`]) gives ∂L/∂(w, μ, Σ) per lobe.
//!
//! Entry points: [`render::render_mixture`], [`render::render_backward`], [`bench::summary`].

pub mod bench;
pub mod budget;
pub mod cpu;
pub mod cutoff;
pub mod exp;
pub mod gpu;
pub mod grad;
pub mod lobe;
pub mod options;
pub mod render;
pub mod shaders;
pub mod tiles;

pub use budget::Truncation;
pub use cutoff::Cutoff;
/// The image, mask and pixel-grid types of the rasteriser's signatures (from gilo-image).
pub use gilo_image::{Filter, Frame, Image, MaskImage};
pub use grad::LobeGrads;
pub use options::{ANY_BIT, Backend, PatchMask, RenderOptions, Tuning, mask_admits};
pub use render::{RenderReport, render_backward, render_mixture, render_mixture_report};
