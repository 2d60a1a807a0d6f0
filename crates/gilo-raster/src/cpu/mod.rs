//! The CPU rayon backend: the same stages and per-lobe/per-pixel functions as the WGSL pipeline.

pub mod backward;
pub mod bin;
pub mod gather;
pub mod simd;

use crate::lobe::RasterLobe;
use crate::tiles::TileGrid;
pub use backward::{RawGrad, RawGradF32};
pub use simd::SimdLevel;

/// Default budget of (tile, lobe) pairs binned at once: 2^25 (128 MiB of u32 indices).
pub const DEFAULT_MAX_PAIRS: u64 = 1 << 25;

/// Work counters of one forward render.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ForwardStats {
    /// Lobes that touched the image.
    pub lobes: u64,
    /// (tile, lobe) pairs binned.
    pub pairs: u64,
    /// Gaussian-pixel evaluations performed by the gather (16 per non-skipped tile row).
    pub evaluations: u64,
    /// Number of binning ranges (1 unless the pair budget forced chunking).
    pub chunks: u64,
}

/// Forward splat on the CPU: bins `lobes` in ranges of at most `max_pairs` pairs and gathers each
/// range into `image` (interleaved W×H×C, accumulated in lobe-index order per pixel).
#[allow(clippy::too_many_arguments)]
pub fn forward(
    level: SimdLevel,
    lobes: &[RasterLobe],
    grid: &TileGrid,
    channels: usize,
    mask: Option<&[u32]>,
    max_pairs: u64,
    image: &mut [f32],
) -> ForwardStats {
    let mut stats = ForwardStats { lobes: lobes.len() as u64, ..Default::default() };
    let max_pairs = max_pairs.max(grid.len() as u64);
    bin::bin_ranges(lobes, grid, max_pairs, &mut |range, bins| {
        let chunk = &lobes[range];
        stats.pairs += bins.pairs() as u64;
        stats.chunks += 1;
        stats.evaluations += gather::gather(level, chunk, bins, grid, channels, mask, image);
    });
    stats
}
