//! CPU backward stage: a per-lobe gather over the pixels the lobe covers (no atomics), the twin
//! of `shaders/backward.wgsl`. Each lobe's sums are accumulated in f64 in a fixed pixel order.

use crate::lobe::{RasterLobe, pixel_weight_grad};
use crate::options::mask_admits;
use crate::tiles::{TILE, TileGrid, for_each_tile, row_may_hit};
use bytemuck::{Pod, Zeroable};
use rayon::prelude::*;

/// Per-lobe sums over covered pixels p (pixel units), with `γ_c = ∂L/∂I_c(p)` and
/// `β = Σ_c γ_c w_c`:
/// `sw_c = Σ γ_c G`, `sg = Σ β G`, `sm = Σ β K Σ_px⁻¹d`, `ss = Σ β K (Σ_px⁻¹d)(Σ_px⁻¹d)ᵀ`.
/// [`crate::grad::finalize`] turns them into ∂L/∂(w, μ, Σ).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RawGrad {
    /// `Σ γ_c G` per channel.
    pub sw: [f64; 4],
    /// `Σ β G`.
    pub sg: f64,
    /// `Σ β K g`, g = Σ_px⁻¹ d.
    pub sm: [f64; 2],
    /// `Σ β K g gᵀ` as (xx, xy, yy).
    pub ss: [f64; 3],
}

/// The GPU's per-lobe output: the [`RawGrad`] sums in f32, 12 floats (last two padding).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Pod, Zeroable)]
pub struct RawGradF32 {
    /// `[sw0, sw1, sw2, sw3, sg, smx, smy, ssxx, ssxy, ssyy, 0, 0]`.
    pub v: [f32; 12],
}

impl From<RawGradF32> for RawGrad {
    fn from(g: RawGradF32) -> Self {
        let v = g.v.map(f64::from);
        RawGrad { sw: [v[0], v[1], v[2], v[3]], sg: v[4], sm: [v[5], v[6]], ss: [v[7], v[8], v[9]] }
    }
}

/// The sums of one lobe (see [`RawGrad`]); `dl` is the grid's rows, interleaved W×H×C.
pub fn lobe_backward(l: &RasterLobe, grid: &TileGrid, channels: usize, mask: Option<&[u32]>, dl: &[f32]) -> RawGrad {
    let mut g = RawGrad::default();
    let w = grid.width as usize;
    for_each_tile(l, grid, |t| {
        let (tx, ty) = (t % grid.tiles_x, t / grid.tiles_x);
        let (ox, oy) = (tx * TILE, ty * TILE);
        for y in oy..(oy + TILE).min(grid.height) {
            let dy = (grid.row0 + y) as f32 + 0.5 - l.my;
            if !row_may_hit(l, dy) {
                continue;
            }
            for x in ox..(ox + TILE).min(grid.width) {
                let p = y as usize * w + x as usize;
                if let Some(m) = mask
                    && !mask_admits(m[p], l.id)
                {
                    continue;
                }
                let gamma = &dl[p * channels..(p + 1) * channels];
                let pg = pixel_weight_grad(l, x as f32 + 0.5 - l.mx, dy);
                let mut beta = 0.0f64;
                for (c, &gc) in gamma.iter().enumerate() {
                    g.sw[c] += gc as f64 * pg.g as f64;
                    beta += gc as f64 * l.w[c] as f64;
                }
                let bk = beta * pg.k as f64;
                let (gx, gy) = (pg.gx as f64, pg.gy as f64);
                g.sg += beta * pg.g as f64;
                g.sm[0] += bk * gx;
                g.sm[1] += bk * gy;
                g.ss[0] += bk * gx * gx;
                g.ss[1] += bk * gx * gy;
                g.ss[2] += bk * gy * gy;
            }
        }
    });
    g
}

/// Backward stage for all lobes, in parallel; `dl` is ∂L/∂image, interleaved W×H×C.
pub fn backward(
    lobes: &[RasterLobe],
    grid: &TileGrid,
    channels: usize,
    mask: Option<&[u32]>,
    dl: &[f32],
) -> Vec<RawGrad> {
    lobes.par_iter().with_min_len(64).map(|l| lobe_backward(l, grid, channels, mask, dl)).collect()
}
