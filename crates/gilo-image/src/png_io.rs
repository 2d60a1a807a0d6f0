//! PNG preview output, PNG input (sRGB → linear) and PNG patch masks.

use crate::colormap::{colour_map_range, colour_map_scalar, exposure, srgb_to_linear, srgb8};
use crate::{Image, MaskImage};
use gilo_core::{GiloError, Result};
use std::fs::File;
use std::io::BufReader;
use std::path::Path;

fn png_error(e: impl std::fmt::Display) -> GiloError {
    GiloError::Format(format!("PNG: {e}"))
}

/// The preview bytes: RGB8 for C ≠ 4, RGBA8 for C = 4 (alpha clamped linearly). Scalar data
/// is colour-mapped over `range`, or over its own range when `None`.
fn preview(img: &Image, range: Option<[f32; 2]>) -> (Vec<u8>, png::ColorType) {
    let c = img.channels;
    if c == 1 {
        let rgb = match range {
            Some([lo, hi]) => colour_map_range(&img.data, lo, hi),
            None => colour_map_scalar(&img.data),
        };
        return (rgb, png::ColorType::Rgb);
    }
    let k = exposure(&img.data, c);
    let out_c = if c == 4 { 4 } else { 3 };
    let mut out = Vec::with_capacity(img.data.len() / c * out_c);
    for p in img.data.chunks_exact(c) {
        for i in 0..3 {
            out.push(p.get(i).map_or(0, |v| srgb8(k * v)));
        }
        if c == 4 {
            out.push((p[3].clamp(0.0, 1.0) * 255.0).round() as u8);
        }
    }
    let ct = if c == 4 { png::ColorType::Rgba } else { png::ColorType::Rgb };
    (out, ct)
}

/// The bytes of an 8-bit PNG preview of `img` (see [`preview`]).
pub(crate) fn encode_png_preview(img: &Image, range: Option<[f32; 2]>) -> Result<Vec<u8>> {
    let (samples, ct) = preview(img, range);
    let mut bytes = Vec::new();
    let mut enc = png::Encoder::new(&mut bytes, img.width, img.height);
    enc.set_color(ct);
    enc.set_depth(png::BitDepth::Eight);
    let mut writer = enc.write_header().map_err(png_error)?;
    writer.write_image_data(&samples).map_err(png_error)?;
    writer.finish().map_err(png_error)?;
    Ok(bytes)
}

/// Raw samples of a PNG without colour transforms: (info, samples as u32 per channel value).
fn decode_raw(path: &Path) -> Result<(png::OutputInfo, Vec<u32>)> {
    let file = File::open(path)?;
    let mut dec = png::Decoder::new(BufReader::new(file));
    dec.set_transformations(png::Transformations::IDENTITY);
    let mut reader = dec.read_info().map_err(png_error)?;
    let size = reader.output_buffer_size().ok_or_else(|| png_error("image too large"))?;
    // Deflate expands at most about 1032:1 and the row filters add nothing, so a header that
    // declares more than that of the file's size is refused before its buffer is allocated.
    let file_len = usize::try_from(std::fs::metadata(path)?.len()).unwrap_or(usize::MAX);
    if size > file_len.saturating_mul(1032) {
        let (w, h) = (reader.info().width, reader.info().height);
        return Err(png_error(format!(
            "the {w}x{h} header declares {size} bytes, more than this {file_len}-byte file holds"
        )));
    }
    let mut buf = vec![0u8; size];
    let info = reader.next_frame(&mut buf).map_err(png_error)?;
    let per_pixel = info.color_type.samples();
    let row_samples = info.width as usize * per_pixel;
    let bits = info.bit_depth as usize;
    let mut out = Vec::with_capacity(row_samples * info.height as usize);
    for row in buf.chunks(info.line_size).take(info.height as usize) {
        for s in 0..row_samples {
            let v = match bits {
                16 => u16::from_be_bytes([row[2 * s], row[2 * s + 1]]) as u32,
                8 => row[s] as u32,
                b => {
                    let bit = s * b;
                    let byte = row[bit / 8];
                    let shift = 8 - b - (bit % 8);
                    ((byte >> shift) & ((1u8 << b) - 1)) as u32
                }
            };
            out.push(v);
        }
    }
    Ok((info, out))
}

/// Reads a grey, grey+alpha, RGB or RGBA PNG (1–16 bit), decoding sRGB to linear.
pub(crate) fn read_png(path: &Path) -> Result<Image> {
    let (info, raw) = decode_raw(path)?;
    use png::ColorType::*;
    let (c_in, c_out) = match info.color_type {
        Grayscale => (1, 1),
        GrayscaleAlpha => (2, 1),
        Rgb => (3, 3),
        Rgba => (4, 4),
        Indexed => {
            return Err(png_error("indexed PNG is not an image input (use it as a --mask)"));
        }
    };
    let max = ((1u32 << info.bit_depth as u32) - 1) as f32;
    let mut data = Vec::with_capacity(raw.len() / c_in * c_out);
    for p in raw.chunks_exact(c_in) {
        for (k, &v) in p.iter().enumerate().take(c_out) {
            let s = v as f32 / max;
            // Alpha stays linear; colour and grey are sRGB-encoded.
            data.push(if k == 3 { s } else { srgb_to_linear(s) });
        }
    }
    Image::from_data(info.width, info.height, c_out, data)
}

/// Reads a patch mask: a greyscale (1–16 bit) or indexed PNG whose sample values (palette
/// indices for indexed images) are the u32 patch ids. Errors name the file.
pub fn read_mask_png(path: &Path) -> Result<MaskImage> {
    let r = (|| {
        let (info, ids) = decode_raw(path)?;
        match info.color_type {
            png::ColorType::Grayscale | png::ColorType::Indexed => {
                Ok(MaskImage { width: info.width, height: info.height, ids })
            }
            other => Err(png_error(format!("a mask must be a greyscale or indexed PNG, got {other:?}"))),
        }
    })();
    r.map_err(|e| e.in_file(path))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_header_larger_than_the_file_holds_is_refused_before_allocating() {
        let dir = std::env::temp_dir().join(format!("gilo-png-header-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("huge.png");
        // A valid header (CRC included) for 60000×60000 RGB8, and an empty zlib stream as data.
        let mut enc = png::Encoder::new(std::io::BufWriter::new(File::create(&path).unwrap()), 60_000, 60_000);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut writer = enc.write_header().unwrap();
        writer.write_chunk(png::chunk::IDAT, &[0x78, 0x9c, 0x03, 0x00, 0x00, 0x00, 0x00, 0x01]).unwrap();
        drop(writer);
        let e = read_png(&path).unwrap_err().to_string();
        assert!(e.contains("declares"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
