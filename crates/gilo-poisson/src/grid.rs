//! The pixel grid over a bounding box, with the `gilo mix render` convention.

use gilo_core::{GiloError, Result};

/// A W×H grid of pixel centres over `bbox = (x0, y0, x1, y1)`.
///
/// Pixel `(i, j)` samples `x = x0 + (i + ½)(x1 − x0)/W`, `y = y0 + (j + ½)(y1 − y0)/H`; row
/// `j = 0` is the first row of an image (at `y0 + ½h`). The flat index is `j·W + i`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PixelGrid {
    /// Width W (pixels along x).
    pub width: u32,
    /// Height H (pixels along y).
    pub height: u32,
    /// `(x0, y0, x1, y1)`.
    pub bbox: [f64; 4],
}

impl PixelGrid {
    /// A grid, checking `W, H ≥ 1` and a finite bbox with `x1 > x0`, `y1 > y0`.
    pub fn new(width: u32, height: u32, bbox: [f64; 4]) -> Result<Self> {
        if width == 0 || height == 0 {
            return Err(GiloError::InvalidArgument(format!("grid size must be at least 1x1, got {width}x{height}")));
        }
        let [x0, y0, x1, y1] = bbox;
        if !bbox.iter().all(|v| v.is_finite()) || x1 <= x0 || y1 <= y0 {
            return Err(GiloError::InvalidArgument(format!("bad bounding box {bbox:?}")));
        }
        Ok(Self { width, height, bbox })
    }

    /// Number of pixels `W·H`.
    pub fn len(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// Whether the grid has no pixels (never, for a grid from [`PixelGrid::new`]).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Pixel size `(hx, hy) = ((x1 − x0)/W, (y1 − y0)/H)`.
    pub fn pixel_size(&self) -> [f64; 2] {
        let [x0, y0, x1, y1] = self.bbox;
        [(x1 - x0) / self.width as f64, (y1 - y0) / self.height as f64]
    }

    /// Centre of pixel `(i, j)`: `(x0 + (i + ½)hx, y0 + (j + ½)hy)`.
    pub fn centre(&self, i: u32, j: u32) -> [f64; 2] {
        let [hx, hy] = self.pixel_size();
        [self.bbox[0] + (i as f64 + 0.5) * hx, self.bbox[1] + (j as f64 + 0.5) * hy]
    }

    /// Centre of the pixel with flat index `j·W + i`.
    pub fn centre_of(&self, index: usize) -> [f64; 2] {
        let w = self.width as usize;
        self.centre((index % w) as u32, (index / w) as u32)
    }

    /// Continuous pixel coordinates of a point: `((x − x0)/hx − ½, (y − y0)/hy − ½)`, so pixel
    /// centres sit at integers.
    pub fn to_pixel(&self, p: [f64; 2]) -> [f64; 2] {
        let [hx, hy] = self.pixel_size();
        [(p[0] - self.bbox[0]) / hx - 0.5, (p[1] - self.bbox[1]) / hy - 0.5]
    }
}
