//! CPU gather stage: each tile adds its lobes, in lobe-index order, into its 16×16 pixels
//! (the twin of `shaders/gather.wgsl`). Tile rows run in parallel; the result is bit-identical
//! across runs and across [`SimdLevel`]s.

// Index loops over parallel fixed-size arrays are the form LLVM vectorises best here.
#![allow(clippy::needless_range_loop)]

use super::bin::Bins;
use super::simd::SimdLevel;
use crate::lobe::{RasterLobe, pixel_weight};
use crate::options::mask_admits;
use crate::tiles::{TILE, TileGrid, row_may_hit};
use rayon::prelude::*;

const T: usize = TILE as usize;

/// A tile's pixels as planar `[channel][row][column]` accumulators.
type Acc<const C: usize> = [[[f32; T]; T]; C];

/// The inner loop: adds `Σ_k w_k G_k(p)` over the listed lobes to every pixel of tile
/// `(ox, oy)` (its top-left pixel), skipping rows the lobe cannot reach; returns the number of
/// Gaussian-pixel evaluations.
#[inline(always)]
fn tile_kernel<const C: usize, const MASK: bool>(
    lobes: &[RasterLobe],
    list: &[u32],
    ox: u32,
    oy: u32,
    mask: &[[u32; T]; T],
    acc: &mut Acc<C>,
) -> u64 {
    let mut evals = 0u64;
    let mut px = [0.0f32; T];
    for (i, p) in px.iter_mut().enumerate() {
        *p = (ox + i as u32) as f32 + 0.5;
    }
    for &k in list {
        let l = &lobes[k as usize];
        let mut dx = [0.0f32; T];
        for i in 0..T {
            dx[i] = px[i] - l.mx;
        }
        for r in 0..T {
            let dy = (oy + r as u32) as f32 + 0.5 - l.my;
            if !row_may_hit(l, dy) {
                continue;
            }
            evals += T as u64;
            let mut e = [0.0f32; T];
            for i in 0..T {
                let v = pixel_weight(l, dx[i], dy);
                e[i] = if MASK && !mask_admits(mask[r][i], l.id) { 0.0 } else { v };
            }
            for c in 0..C {
                let w = l.w[c];
                for i in 0..T {
                    acc[c][r][i] += w * e[i];
                }
            }
        }
    }
    evals
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn tile_kernel_avx2<const C: usize, const MASK: bool>(
    lobes: &[RasterLobe],
    list: &[u32],
    ox: u32,
    oy: u32,
    mask: &[[u32; T]; T],
    acc: &mut Acc<C>,
) -> u64 {
    tile_kernel::<C, MASK>(lobes, list, ox, oy, mask, acc)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn tile_kernel_avx512<const C: usize, const MASK: bool>(
    lobes: &[RasterLobe],
    list: &[u32],
    ox: u32,
    oy: u32,
    mask: &[[u32; T]; T],
    acc: &mut Acc<C>,
) -> u64 {
    tile_kernel::<C, MASK>(lobes, list, ox, oy, mask, acc)
}

/// Runs the kernel at `level` (which must be supported by this CPU; see [`SimdLevel::detect`]).
#[inline]
fn run_kernel<const C: usize, const MASK: bool>(
    level: SimdLevel,
    lobes: &[RasterLobe],
    list: &[u32],
    ox: u32,
    oy: u32,
    mask: &[[u32; T]; T],
    acc: &mut Acc<C>,
) -> u64 {
    match level {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: callers only pass levels reported by `SimdLevel::detect`/`available`.
        SimdLevel::Avx512 => unsafe { tile_kernel_avx512::<C, MASK>(lobes, list, ox, oy, mask, acc) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        SimdLevel::Avx2 => unsafe { tile_kernel_avx2::<C, MASK>(lobes, list, ox, oy, mask, acc) },
        _ => tile_kernel::<C, MASK>(lobes, list, ox, oy, mask, acc),
    }
}

/// Gathers one band of 16 image rows (tile row `ty`) for C channels.
#[allow(clippy::too_many_arguments)]
fn gather_row<const C: usize, const MASK: bool>(
    level: SimdLevel,
    lobes: &[RasterLobe],
    bins: &Bins,
    grid: &TileGrid,
    ty: u32,
    mask: Option<&[u32]>,
    band: &mut [f32],
) -> u64 {
    let w = grid.width as usize;
    let rows = band.len() / (w * C);
    let mut evals = 0;
    let mut acc: Acc<C> = [[[0.0; T]; T]; C];
    let mut mtile = [[u32::MAX; T]; T];
    for tx in 0..grid.tiles_x {
        let list = bins.tile((ty * grid.tiles_x + tx) as usize);
        if list.is_empty() {
            continue;
        }
        let (ox, oy) = (tx * TILE, grid.row0 + ty * TILE);
        let cols = (grid.width - ox).min(TILE) as usize;
        for r in 0..rows {
            for i in 0..cols {
                let p = (r * w + ox as usize + i) * C;
                for c in 0..C {
                    acc[c][r][i] = band[p + c];
                }
            }
        }
        if let Some(m) = mask {
            for (r, mrow) in mtile.iter_mut().enumerate().take(rows) {
                let start = ((ty * TILE) as usize + r) * w + ox as usize;
                mrow[..cols].copy_from_slice(&m[start..start + cols]);
            }
        }
        evals += run_kernel::<C, MASK>(level, lobes, list, ox, oy, &mtile, &mut acc);
        for r in 0..rows {
            for i in 0..cols {
                let p = (r * w + ox as usize + i) * C;
                for c in 0..C {
                    band[p + c] = acc[c][r][i];
                }
            }
        }
    }
    evals
}

fn gather_c<const C: usize, const MASK: bool>(
    level: SimdLevel,
    lobes: &[RasterLobe],
    bins: &Bins,
    grid: &TileGrid,
    mask: Option<&[u32]>,
    image: &mut [f32],
) -> u64 {
    let band = T * grid.width as usize * C;
    image
        .par_chunks_mut(band)
        .enumerate()
        .map(|(ty, rows)| gather_row::<C, MASK>(level, lobes, bins, grid, ty as u32, mask, rows))
        .sum()
}

/// Gather stage: adds every binned lobe into `image` (interleaved W×H×C, C = `channels` in
/// 1..=4), where the pixel value is `Σ_k w_k G_k(p)` and, with a `mask` (W×H ids), a lobe adds
/// only where the mask admits it ([`mask_admits`]). Returns the number of Gaussian-pixel evaluations.
pub fn gather(
    level: SimdLevel,
    lobes: &[RasterLobe],
    bins: &Bins,
    grid: &TileGrid,
    channels: usize,
    mask: Option<&[u32]>,
    image: &mut [f32],
) -> u64 {
    macro_rules! go {
        ($c:literal) => {
            match mask {
                Some(_) => gather_c::<$c, true>(level, lobes, bins, grid, mask, image),
                None => gather_c::<$c, false>(level, lobes, bins, grid, mask, image),
            }
        };
    }
    match channels {
        1 => go!(1),
        2 => go!(2),
        3 => go!(3),
        _ => go!(4),
    }
}
