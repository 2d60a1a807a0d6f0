//! 16×16 tiles and the exact ellipse–tile test that binning uses (mirrored in `common.wgsl`).
//!
//! A lobe's support is the ellipse `q(d) = ‖U d‖² ≤ q_cut`. A tile is hit when the minimum of `q`
//! over the rectangle spanned by the tile's in-image pixel centres is at most `q_cut`. That
//! minimum is 0 when the mean lies inside the rectangle and otherwise lies on an edge, where the
//! 1D minimiser is closed-form: on `dx = c`, `u2 = 0` at `dy = −u21·c/u22`; on `dy = c`,
//! `dx = −u21·u22·c/(u11² + u21²)`; each is clamped to the edge.

use crate::exp::{fmax, fmin};
use crate::lobe::{RasterLobe, mahalanobis};

/// Tile side in pixels.
pub const TILE: u32 = 16;

/// The tiles covering a W×H image, or a band of H rows starting at frame row `row0`:
/// `ceil(W/16) × ceil(H/16)`, numbered row-major. Pixel coordinates stay those of the whole
/// frame, so a band computes exactly what the whole image computes there.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TileGrid {
    /// Image width in pixels.
    pub width: u32,
    /// Rows in this grid.
    pub height: u32,
    /// Frame row of the grid's first row (0 for a whole image; a multiple of 16).
    pub row0: u32,
    /// Tiles per row, `ceil(W/16)`.
    pub tiles_x: u32,
    /// Tile rows, `ceil(H/16)`.
    pub tiles_y: u32,
}

impl TileGrid {
    /// The grid of a W×H image.
    pub fn new(width: u32, height: u32) -> Self {
        Self::band(width, height, 0)
    }

    /// The grid of rows `row0..row0 + height` of a W-wide frame.
    pub fn band(width: u32, height: u32, row0: u32) -> Self {
        Self { width, height, row0, tiles_x: width.div_ceil(TILE), tiles_y: height.div_ceil(TILE) }
    }

    /// Number of tiles.
    pub fn len(&self) -> usize {
        self.tiles_x as usize * self.tiles_y as usize
    }

    /// True for an empty grid.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Pixel indices `i` with centre `i + ½ ∈ [c − e, c + e]`, clipped to `first..first + n`;
/// `None` if empty.
#[inline]
pub fn pixel_span(c: f32, e: f32, first: u32, n: u32) -> Option<(u32, u32)> {
    let lo = fmax((c - e - 0.5).ceil(), first as f32);
    let hi = fmin((c + e - 0.5).floor(), (first + n) as f32 - 1.0);
    if lo > hi {
        return None;
    }
    Some((lo as u32, hi as u32))
}

/// Inclusive tile rectangle `[tx0, ty0, tx1, ty1]` of the lobe's bounding box, if it is on-image.
#[inline]
pub fn tile_rect(l: &RasterLobe, grid: &TileGrid) -> Option<[u32; 4]> {
    let (i0, i1) = pixel_span(l.mx, l.ext_x, 0, grid.width)?;
    let (j0, j1) = pixel_span(l.my, l.ext_y, grid.row0, grid.height)?;
    let (j0, j1) = (j0 - grid.row0, j1 - grid.row0);
    Some([i0 / TILE, j0 / TILE, i1 / TILE, j1 / TILE])
}

/// Exact test: does the support ellipse meet the rectangle of tile (tx, ty)'s pixel centres? (Minimum of `q` over the tile's in-image centre rectangle ≤ `q_cut`.)
#[inline]
pub fn ellipse_hits_tile(l: &RasterLobe, grid: &TileGrid, tx: u32, ty: u32) -> bool {
    let xa = (tx * TILE) as f32 + 0.5 - l.mx;
    let xb = (((tx + 1) * TILE).min(grid.width) - 1) as f32 + 0.5 - l.mx;
    let ya = (grid.row0 + ty * TILE) as f32 + 0.5 - l.my;
    let yb = (grid.row0 + ((ty + 1) * TILE).min(grid.height) - 1) as f32 + 0.5 - l.my;
    if xa <= 0.0 && xb >= 0.0 && ya <= 0.0 && yb >= 0.0 {
        return true;
    }
    let clamp = |v: f32, lo: f32, hi: f32| fmin(fmax(v, lo), hi);
    let sy = -l.u21 / l.u22;
    let sx = -(l.u21 * l.u22) / (l.u11 * l.u11 + l.u21 * l.u21);
    let qa = mahalanobis(l, xa, clamp(sy * xa, ya, yb));
    let qb = mahalanobis(l, xb, clamp(sy * xb, ya, yb));
    let qc = mahalanobis(l, clamp(sx * ya, xa, xb), ya);
    let qd = mahalanobis(l, clamp(sx * yb, xa, xb), yb);
    fmin(fmin(qa, qb), fmin(qc, qd)) <= l.q_cut
}

/// Calls `f(tile_index)` for every tile the lobe's support hits, in row-major order. The count
/// and emit passes both go through this one function.
#[inline]
pub fn for_each_tile(l: &RasterLobe, grid: &TileGrid, mut f: impl FnMut(u32)) {
    let Some([tx0, ty0, tx1, ty1]) = tile_rect(l, grid) else {
        return;
    };
    for ty in ty0..=ty1 {
        for tx in tx0..=tx1 {
            if ellipse_hits_tile(l, grid, tx, ty) {
                f(ty * grid.tiles_x + tx);
            }
        }
    }
}

/// Whether row offset `dy` can meet the support: `|dy| ≤ ext_y` (rows beyond it have `q > q_cut`
/// for every `dx`, since `min_dx q = dy²/Σ_px,yy`).
#[inline(always)]
pub fn row_may_hit(l: &RasterLobe, dy: f32) -> bool {
    dy.abs() <= l.ext_y
}
