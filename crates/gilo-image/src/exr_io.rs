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

/// Reads the first valid layer of an EXR at its largest resolution.
pub(crate) fn read_exr(path: &Path) -> Result<Image> {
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
