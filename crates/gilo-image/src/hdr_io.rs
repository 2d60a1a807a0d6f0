//! Radiance `.hdr` (RGBE) input through the `image` crate, as linear RGB f32.

use crate::{Image, MAX_SIDE};
use gilo_core::{GiloError, Result};
use image::codecs::hdr::HdrDecoder;
use image::{DynamicImage, ImageDecoder};
use std::fs::File;
use std::io::BufReader;
use std::path::Path;

fn hdr_error(e: impl std::fmt::Display) -> GiloError {
    GiloError::Format(format!("Radiance HDR: {e}"))
}

/// Reads a Radiance RGBE file (flat or run-length encoded) into a 3-channel linear image.
///
/// The header's size is checked against [`MAX_SIDE`] before any pixel memory is allocated, and
/// the decoder keeps the `image` crate's default allocation limit.
pub(crate) fn read_hdr(path: &Path) -> Result<Image> {
    let decoder = HdrDecoder::new(BufReader::new(File::open(path)?)).map_err(hdr_error)?;
    let (width, height) = decoder.dimensions();
    if width == 0 || height == 0 || width > MAX_SIDE || height > MAX_SIDE {
        return Err(hdr_error(format!("image size {width}x{height} is outside 1..={MAX_SIDE} per side")));
    }
    let rgb = DynamicImage::from_decoder(decoder).map_err(hdr_error)?.into_rgb32f();
    Image::from_data(width, height, 3, rgb.into_raw())
}
