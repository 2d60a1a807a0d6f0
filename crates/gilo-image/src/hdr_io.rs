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

/// Most pixels a file may declare per byte of its length. Run-length encoding compresses a
/// flat sky by at most about 60× (4 + 8·⌈W/127⌉ bytes per scanline, against 4W), so 128 pixels
/// per byte (1.5 KB of decoded f32 RGB per byte) admits every real map, while a truncated or
/// corrupted header that declares millions of pixels in a few kilobytes is refused before its
/// pixels are allocated.
pub(crate) const MAX_PIXELS_PER_BYTE: u64 = 128;

/// Reads a Radiance RGBE file (flat or run-length encoded) into a 3-channel linear image.
///
/// Before any pixel memory is allocated, the header's size is checked against [`MAX_SIDE`] and
/// against the file's length ([`MAX_PIXELS_PER_BYTE`]); the decoder keeps the `image` crate's
/// default allocation limit.
pub(crate) fn read_hdr(path: &Path) -> Result<Image> {
    let file = File::open(path)?;
    let length = file.metadata()?.len();
    let decoder = HdrDecoder::new(BufReader::new(file)).map_err(hdr_error)?;
    let (width, height) = decoder.dimensions();
    if width == 0 || height == 0 || width > MAX_SIDE || height > MAX_SIDE {
        return Err(hdr_error(format!("image size {width}x{height} is outside 1..={MAX_SIDE} per side")));
    }
    let pixels = u64::from(width) * u64::from(height);
    if pixels > MAX_PIXELS_PER_BYTE * length {
        return Err(hdr_error(format!(
            "the header declares {width}x{height} pixels, more than {MAX_PIXELS_PER_BYTE} per byte of a {length}-byte file (truncated or corrupt)"
        )));
    }
    let rgb = DynamicImage::from_decoder(decoder).map_err(hdr_error)?.into_rgb32f();
    Image::from_data(width, height, 3, rgb.into_raw())
}
