//! EXR read/write (linear f32; half and u32 samples are converted on read).

use crate::Image;
use exr::prelude::*;
use gilo_core::{GiloError, Result};
use std::path::Path;

/// Channel names written for C = 1..=4 channels.
fn channel_names(channels: usize) -> &'static [&'static str] {
    match channels {
        1 => &["Y"],
        2 => &["R", "G"],
        3 => &["R", "G", "B"],
        _ => &["R", "G", "B", "A"],
    }
}

fn exr_error(e: exr::error::Error) -> GiloError {
    GiloError::Format(format!("EXR: {e}"))
}

/// The EXR file bytes of `img` (f32 samples, lossless compression).
pub(crate) fn encode_exr(img: &Image) -> Result<Vec<u8>> {
    let (w, h, c) = (img.width as usize, img.height as usize, img.channels);
    let list: Vec<AnyChannel<FlatSamples>> = channel_names(c)
        .iter()
        .enumerate()
        .map(|(k, name)| {
            let samples: Vec<f32> = img.data.iter().skip(k).step_by(c).copied().collect();
            AnyChannel::new(*name, FlatSamples::F32(samples))
        })
        .collect();
    let layer = Layer::new(
        (w, h),
        LayerAttributes::default(),
        Encoding::SMALL_LOSSLESS,
        AnyChannels::sort(SmallVec::from_vec(list)),
    );
    let mut bytes = std::io::Cursor::new(Vec::new());
    exr::prelude::Image::from_layer(layer).write().to_buffered(&mut bytes).map_err(exr_error)?;
    Ok(bytes.into_inner())
}

/// The most that `compression` can expand a file's bytes: 1 uncompressed, 64 for RLE (two bytes
/// for a run of 128), deflate's limit (about 1032) for the ZIP methods, and a generous 4096 for
/// the others.
fn max_expansion(compression: Compression) -> usize {
    match compression {
        Compression::Uncompressed => 1,
        Compression::RLE => 64,
        Compression::ZIP1 | Compression::ZIP16 => 1032,
        _ => 4096,
    }
}

/// Refuses a file whose headers declare more samples than its bytes hold. The exr crate
/// allocates every declared sample before it reads a block, so a corrupt data window would
/// otherwise cost gigabytes (or abort) before the missing data shows. Each check holds for any
/// valid file: the declared samples fit the compression's largest expansion of the file's size;
/// the offset table points into the pixel data (a taller window reads pixel bytes as offsets);
/// the first block decompresses to its declared size (a wider window does not; files with deep
/// layers skip this one).
fn check_declared_size(path: &Path) -> Result<()> {
    use exr::block::reader::ChunksReader;
    let file_len = usize::try_from(std::fs::metadata(path)?.len()).unwrap_or(usize::MAX);
    let reader = exr::block::read(std::io::BufReader::new(std::fs::File::open(path)?), false).map_err(exr_error)?;
    for header in reader.headers().iter().filter(|h| !h.deep) {
        let declared = header.layer_size.area().saturating_mul(header.channels.bytes_per_pixel);
        if declared > max_expansion(header.compression).saturating_mul(file_len) {
            return Err(GiloError::Format(format!(
                "EXR: the {}x{} data window declares {declared} bytes of samples, more than this {file_len}-byte file can hold",
                header.layer_size.width(),
                header.layer_size.height()
            )));
        }
    }
    if reader.headers().iter().all(|h| !h.deep) {
        let mut blocks = reader.all_chunks(true).map_err(exr_error)?.sequential_decompressor(false);
        if let Some(first) = blocks.decompress_next_block() {
            first.map_err(exr_error)?;
        }
    }
    Ok(())
}

/// Reads the first valid layer of an EXR at its largest resolution.
pub(crate) fn read_exr(path: &Path) -> Result<Image> {
    check_declared_size(path)?;
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .from_file(path)
        .map_err(exr_error)?;
    let layer = image.layer_data;
    let size = layer.size;
    let chans = &layer.channel_data.list;
    let find = |n: &str| chans.iter().position(|c| c.name.to_string() == n);
    // Order: RGB(A) if present, else Y, else R,G, else the file's (alphabetical) order.
    let order: Vec<usize> = if let (Some(r), Some(g), Some(b)) = (find("R"), find("G"), find("B")) {
        let mut o = vec![r, g, b];
        o.extend(find("A"));
        o
    } else if let Some(y) = find("Y") {
        vec![y]
    } else if let (Some(r), Some(g)) = (find("R"), find("G")) {
        vec![r, g]
    } else {
        (0..chans.len()).collect()
    };
    if order.is_empty() || order.len() > 4 {
        return Err(GiloError::Format(format!("EXR has {} channels; expected Y, R,G, R,G,B or R,G,B,A", chans.len())));
    }
    let c = order.len();
    let n = size.0 * size.1;
    let mut data = vec![0.0f32; n * c];
    for (k, &ci) in order.iter().enumerate() {
        for (i, v) in chans[ci].sample_data.values_as_f32().enumerate().take(n) {
            data[i * c + k] = v;
        }
    }
    Image::from_data(size.0 as u32, size.1 as u32, c, data)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_data_window_larger_than_the_file_holds_is_refused_before_allocating() {
        let dir = std::env::temp_dir().join(format!("gilo-exr-window-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("window.exr");
        let original = encode_exr(&Image::zeros(8, 4, 3)).unwrap();
        std::fs::write(&path, &original).unwrap();
        assert!(check_declared_size(&path).is_ok() && read_exr(&path).is_ok());
        // The box2i value follows "dataWindow\0box2i\0" and its 4-byte size: x0, y0, x1, y1.
        let key = b"dataWindow\0box2i\0";
        let window = original.windows(key.len()).position(|w| w == key).unwrap() + key.len() + 4;
        // Wider (the first block is short), taller (the offset table runs into the pixels),
        // absurdly taller (more than any compression of the file could hold).
        for (field, value) in [(2, 71), (3, 63), (3, 1 << 28)] {
            let mut bytes = original.clone();
            bytes[window + 4 * field..window + 4 * field + 4].copy_from_slice(&i32::to_le_bytes(value));
            std::fs::write(&path, &bytes).unwrap();
            // Refused by the check, before the exr crate allocates the declared samples.
            assert!(check_declared_size(&path).is_err(), "field {field} = {value}");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
