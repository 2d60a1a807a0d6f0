//! f32 images and u32 patch masks, and the dispatch of their files by extension.
//!
//! * EXR is linear f32. Channel names: C = 1 → `Y`; 2 → `R,G`; 3 → `R,G,B`; 4 → `R,G,B,A`.
//!   Reading accepts any of these (and half or u32 samples, e.g. RGB half environment maps).
//! * Radiance `.hdr` (RGBE) reads as linear RGB, the other common environment-map format.
//! * PNG output is a preview: RGB is tone-mapped, scalar data colour-mapped
//!   ([`colormap`](crate::colormap)). PNG input is decoded from sRGB to linear.
//! * Masks are greyscale or indexed PNGs whose sample values (palette indices) are patch ids.
//! * Writes are atomic ([`write_atomically`]): a temporary sibling, fsync, then a rename.
//!
//! Errors name the file (`path: problem`).

use crate::{exr_io, hdr_io, png_io};
use gilo_core::io::write_atomically;
use gilo_core::{GiloError, Result};
use std::path::Path;

/// A W×H image of C f32 channels, interleaved (`data[(y·W + x)·C + c]`), row 0 first.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    /// Width W.
    pub width: u32,
    /// Height H.
    pub height: u32,
    /// Channels C (1..=4).
    pub channels: usize,
    /// `W·H·C` samples.
    pub data: Vec<f32>,
}

/// A W×H u32 patch-id image (`ids[y·W + x]`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MaskImage {
    /// Width W.
    pub width: u32,
    /// Height H.
    pub height: u32,
    /// `W·H` ids.
    pub ids: Vec<u32>,
}

impl Image {
    /// A zero image.
    pub fn zeros(width: u32, height: u32, channels: usize) -> Self {
        Self { width, height, channels, data: vec![0.0; width as usize * height as usize * channels] }
    }

    /// An image from interleaved samples, checking `data.len() = W·H·C` and `1 ≤ C ≤ 4`.
    pub fn from_data(width: u32, height: u32, channels: usize, data: Vec<f32>) -> Result<Self> {
        if !(1..=4).contains(&channels) {
            return Err(GiloError::InvalidArgument(format!("images have 1..=4 channels, got {channels}")));
        }
        if data.len() != width as usize * height as usize * channels {
            return Err(GiloError::Dimension(format!(
                "{width}x{height}x{channels} image needs {} samples, got {}",
                width as usize * height as usize * channels,
                data.len()
            )));
        }
        Ok(Self { width, height, channels, data })
    }

    /// Sample (x, y, c).
    pub fn get(&self, x: u32, y: u32, c: usize) -> f32 {
        self.data[(y as usize * self.width as usize + x as usize) * self.channels + c]
    }

    /// `max |v|` over all samples (0 for an empty image).
    pub fn max_abs(&self) -> f32 {
        self.data.iter().fold(0.0f32, |m, v| m.max(v.abs()))
    }

    /// `max |a − b|` over all samples of two images of the same shape.
    pub fn max_abs_diff(&self, other: &Image) -> Result<f32> {
        if (self.width, self.height, self.channels) != (other.width, other.height, other.channels) {
            return Err(GiloError::Dimension("images differ in shape".into()));
        }
        Ok(self.data.iter().zip(&other.data).fold(0.0f32, |m, (a, b)| m.max((a - b).abs())))
    }

    /// Writes `.exr` (linear) or `.png` (preview) by the file extension, atomically.
    pub fn write(&self, path: &Path) -> Result<()> {
        let bytes = match extension(path).as_deref() {
            Some("exr") => exr_io::encode_exr(self),
            Some("png") => png_io::encode_png_preview(self, None),
            _ => Err(GiloError::InvalidArgument("output must end in .exr or .png".into())),
        };
        bytes.map_err(|e| e.in_file(path)).and_then(|b| write_atomically(path, &b))
    }

    /// Writes a `.png` preview of a scalar image colour-mapped over `[lo, hi]` (see
    /// [`colour_map_range`](crate::colormap::colour_map_range)), so that several images share
    /// one scale; atomically.
    pub fn write_png_range(&self, path: &Path, lo: f32, hi: f32) -> Result<()> {
        let bytes = match (extension(path).as_deref(), self.channels) {
            (Some("png"), 1) => png_io::encode_png_preview(self, Some([lo, hi])),
            (Some("png"), c) => Err(GiloError::InvalidArgument(format!("a scale applies to 1 channel, not {c}"))),
            _ => Err(GiloError::InvalidArgument("a scaled preview must end in .png".into())),
        };
        bytes.map_err(|e| e.in_file(path)).and_then(|b| write_atomically(path, &b))
    }

    /// Reads an `.exr` (any float type, up to 4 channels), a Radiance `.hdr` (linear RGB) or a
    /// `.png` (sRGB decoded to linear).
    pub fn read(path: &Path) -> Result<Image> {
        let r = match extension(path).as_deref() {
            Some("exr") => exr_io::read_exr(path),
            Some("hdr") => hdr_io::read_hdr(path),
            Some("png") => png_io::read_png(path),
            _ => Err(GiloError::InvalidArgument("input image must end in .exr, .hdr or .png".into())),
        };
        r.map_err(|e| e.in_file(path))
    }
}

fn extension(path: &Path) -> Option<String> {
    path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase())
}
