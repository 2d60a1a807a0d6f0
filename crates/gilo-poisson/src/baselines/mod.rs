//! Fixed-output-basis baselines at an equal number of floats (the paper's Fig. 9).
//!
//! Each compresses, per vertex `v` of a coarse [`VertexGrid`], the 1D function
//! `P(x_v, ·)` on the reference's `B` bins, and solves by
//! `u(x_v) = ∫ P̃(x_v, z) g(z) dz ≈ Σ_b P̃_b(x_v) g(z_b) Δz`, then interpolates `u` bilinearly
//! from the vertices to the reference's pixels and masks it. [`VertexBaseline::floats`] counts
//! what is stored, for comparison with a 3D Gaussian kernel (10 floats per lobe).
//!
//! * [`haar::HaarTopK`]: the K largest orthonormal Haar coefficients (index + value).
//! * [`gauss1d::Gaussians1d`]: K 1D Gaussians (weight, mean, variance) fitted by EM.

pub mod gauss1d;
pub mod haar;

use crate::reference::ReferenceVolume;
use gilo_core::{GiloError, Result};
use gilo_image::Frame;
use gilo_image::Image;

/// An `nx × ny` grid of vertices spanning a bbox corner to corner:
/// vertex `(a, b)` sits at `(x0 + a(x1 − x0)/(nx − 1), y0 + b(y1 − y0)/(ny − 1))`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VertexGrid {
    /// Vertices along x (≥ 2).
    pub nx: usize,
    /// Vertices along y (≥ 2).
    pub ny: usize,
    /// `(x0, y0, x1, y1)`.
    pub bbox: [f64; 4],
}

impl VertexGrid {
    /// A grid, checking `nx, ny ≥ 2`.
    pub fn new(nx: usize, ny: usize, bbox: [f64; 4]) -> Result<Self> {
        if nx < 2 || ny < 2 {
            return Err(GiloError::InvalidArgument(format!(
                "a vertex grid needs at least 2x2 vertices, got {nx}x{ny}"
            )));
        }
        Frame::new(1, 1, bbox)?;
        Ok(Self { nx, ny, bbox })
    }

    /// Number of vertices `nx·ny`.
    pub fn len(&self) -> usize {
        self.nx * self.ny
    }

    /// Whether the grid has no vertices (never, for a grid from [`VertexGrid::new`]).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Position of vertex `b·nx + a`.
    pub fn position(&self, index: usize) -> [f64; 2] {
        let (a, b) = (index % self.nx, index / self.nx);
        let [x0, y0, x1, y1] = self.bbox;
        [x0 + a as f64 * (x1 - x0) / (self.nx - 1) as f64, y0 + b as f64 * (y1 - y0) / (self.ny - 1) as f64]
    }

    /// Bilinear interpolation of per-vertex `values` at `p` (clamped to the bbox):
    /// `Σ (1 − |gx − a|)(1 − |gy − b|) v_{a,b}` over the cell's four corners, `g = (p − x0)/(x1 − x0)·(n − 1)`.
    pub fn interpolate(&self, values: &[f64], p: [f64; 2]) -> f64 {
        let [x0, y0, x1, y1] = self.bbox;
        let gx = ((p[0] - x0) / (x1 - x0) * (self.nx - 1) as f64).clamp(0.0, (self.nx - 1) as f64);
        let gy = ((p[1] - y0) / (y1 - y0) * (self.ny - 1) as f64).clamp(0.0, (self.ny - 1) as f64);
        let (a, b) = ((gx as usize).min(self.nx - 2), (gy as usize).min(self.ny - 2));
        let (fx, fy) = (gx - a as f64, gy - b as f64);
        let v = |a: usize, b: usize| values[b * self.nx + a];
        (1.0 - fy) * ((1.0 - fx) * v(a, b) + fx * v(a + 1, b)) + fy * ((1.0 - fx) * v(a, b + 1) + fx * v(a + 1, b + 1))
    }
}

/// The vertex grid of a baseline together with the reference's pixel grid and mask.
#[derive(Debug, Clone)]
pub struct VertexField {
    /// The vertices.
    pub vertices: VertexGrid,
    /// The output pixel grid (the reference's).
    pub pixels: Frame,
    /// The reference's interior mask.
    pub mask: Vec<f32>,
    /// Bins B of the reference.
    pub z_bins: usize,
}

impl VertexField {
    /// The field over the reference's bbox, and the density column `P(x_v, ·)` at every vertex.
    ///
    /// A vertex takes the mask-weighted bilinear interpolation of the four reference pixels
    /// around it, `Σ w_p m_p P(p, ·) / Σ w_p m_p`; with no interior pixel among them, the column
    /// of the nearest interior pixel within one vertex spacing (plus two pixels), else zeros.
    pub fn sample(reference: &ReferenceVolume, nx: usize, ny: usize) -> Result<(Self, Vec<Vec<f64>>)> {
        let vertices = VertexGrid::new(nx, ny, reference.bbox)?;
        let pixels = reference.grid()?;
        let (w, h) = (pixels.width as usize, pixels.height as usize);
        let inside = |i: usize, j: usize| reference.mask[j * w + i] != 0.0;
        let reach = ((w as f64 / (nx - 1) as f64).max(h as f64 / (ny - 1) as f64)).ceil() as usize + 2;
        let columns = (0..vertices.len())
            .map(|v| {
                let g = pixels.to_pixel(vertices.position(v));
                let (gx, gy) = (g[0].clamp(0.0, (w - 1) as f64), g[1].clamp(0.0, (h - 1) as f64));
                let (i0, j0) = ((gx as usize).min(w.saturating_sub(2)), (gy as usize).min(h.saturating_sub(2)));
                let (fx, fy) = (gx - i0 as f64, gy - j0 as f64);
                let mut col = vec![0.0; reference.z_bins];
                let mut total = 0.0;
                for (di, dj, wt) in
                    [(0, 0, (1.0 - fx) * (1.0 - fy)), (1, 0, fx * (1.0 - fy)), (0, 1, (1.0 - fx) * fy), (1, 1, fx * fy)]
                {
                    let (i, j) = ((i0 + di).min(w - 1), (j0 + dj).min(h - 1));
                    if wt > 0.0 && inside(i, j) {
                        total += wt;
                        col.iter_mut().zip(reference.column(j * w + i)).for_each(|(c, p)| *c += wt * p);
                    }
                }
                if total > 0.0 {
                    col.iter_mut().for_each(|c| *c /= total);
                } else if let Some(p) = nearest_interior(&inside, w, h, gx.round() as usize, gy.round() as usize, reach)
                {
                    col = reference.column(p);
                }
                col
            })
            .collect();
        Ok((Self { vertices, pixels, mask: reference.mask.clone(), z_bins: reference.z_bins }, columns))
    }

    /// Bilinear interpolation of per-vertex `u` to the interior pixels (0 outside).
    pub fn to_image(&self, vertex_u: &[f64]) -> Image {
        let data = (0..self.pixels.pixels())
            .map(|p| {
                if self.mask[p] == 0.0 {
                    return 0.0;
                }
                let u = self.vertices.interpolate(vertex_u, self.pixels.centre_of(p));
                if u.is_finite() { u as f32 } else { 0.0 }
            })
            .collect();
        Image { width: self.pixels.width, height: self.pixels.height, channels: 1, data }
    }

    /// `g` at the bin centres, times `Δz`: `g(z_b)/B`.
    pub fn weighted_g(&self, g: &dyn Fn(f64) -> f64) -> Vec<f64> {
        let b = self.z_bins as f64;
        (0..self.z_bins).map(|k| g((k as f64 + 0.5) / b) / b).collect()
    }
}

/// The flat index of the interior pixel nearest to `(ci, cj)` (by square rings, Euclidean within
/// a ring), searching up to `reach` pixels away.
fn nearest_interior(
    inside: &impl Fn(usize, usize) -> bool,
    w: usize,
    h: usize,
    ci: usize,
    cj: usize,
    reach: usize,
) -> Option<usize> {
    for r in 1..=reach {
        let mut best: Option<(usize, usize)> = None;
        let (lo_i, hi_i) = (ci.saturating_sub(r), (ci + r).min(w - 1));
        let (lo_j, hi_j) = (cj.saturating_sub(r), (cj + r).min(h - 1));
        for j in lo_j..=hi_j {
            for i in lo_i..=hi_i {
                if i.abs_diff(ci).max(j.abs_diff(cj)) == r && inside(i, j) {
                    let d = i.abs_diff(ci).pow(2) + j.abs_diff(cj).pow(2);
                    if best.is_none_or(|(bd, _)| d < bd) {
                        best = Some((d, j * w + i));
                    }
                }
            }
        }
        if let Some((_, p)) = best {
            return Some(p);
        }
    }
    None
}

/// A per-vertex compression of the reference with a shared solve.
pub trait VertexBaseline {
    /// Short name for tables (`"haar-top-k"`, `"gauss-1d"`).
    fn name(&self) -> &'static str;
    /// Total stored floats over all vertices.
    fn floats(&self) -> usize;
    /// The vertex field (grid, pixels, mask).
    fn field(&self) -> &VertexField;
    /// `u(x_v) = Σ_b P̃_b(x_v) gw_b` at every vertex, given `gw_b = g(z_b) Δz`.
    fn vertex_values(&self, gw: &[f64]) -> Vec<f64>;

    /// The solution for boundary values `g`: per-vertex `u`, bilinear to pixels, masked.
    fn solve(&self, g: &dyn Fn(f64) -> f64) -> Image {
        let field = self.field();
        field.to_image(&self.vertex_values(&field.weighted_g(g)))
    }
}
