//! The pixel grid: image size and world domain, with the pixel-centre convention of issue 3.
//! One convention for every crate: the rasteriser's frame and the Poisson solver's grid are the
//! same [`Frame`].
//!
//! Pixel (column i, row j; row 0 is the first row of the file) samples
//! `x = x0 + (i + ½)·hx`, `y = y0 + (j + ½)·hy` with `hx = (x1 − x0)/W`, `hy = (y1 − y0)/H`.
//! Pixel coordinates are `u = (x − x0)/hx`, `v = (y − y0)/hy`, so pixel centres sit at
//! `(i + ½, j + ½)`.

use gilo_core::{GiloError, Result};
use std::str::FromStr;

/// Image size and world domain `[x0, y0, x1, y1]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    /// Image width W in pixels.
    pub width: u32,
    /// Image height H in pixels.
    pub height: u32,
    /// World x of the left edge of column 0.
    pub x0: f64,
    /// World y of the top edge of row 0.
    pub y0: f64,
    /// World x of the right edge of the last column (as given, so `bbox()` round-trips exactly).
    pub x1: f64,
    /// World y of the bottom edge of the last row (as given).
    pub y1: f64,
    /// Pixel width `hx = (x1 − x0)/W`.
    pub hx: f64,
    /// Pixel height `hy = (y1 − y0)/H`.
    pub hy: f64,
}

/// Largest accepted image side, in pixels (keeps pixel coordinates exact in f32).
pub const MAX_SIDE: u32 = 1 << 16;

impl Frame {
    /// A W×H grid over `domain = [x0, y0, x1, y1]`; needs `x1 > x0`, `y1 > y0`, finite values and
    /// `1 ≤ W, H ≤ 65536`.
    pub fn new(width: u32, height: u32, domain: [f64; 4]) -> Result<Self> {
        let [x0, y0, x1, y1] = domain;
        if width == 0 || height == 0 || width > MAX_SIDE || height > MAX_SIDE {
            return Err(GiloError::InvalidArgument(format!(
                "image size {width}x{height} must be between 1 and {MAX_SIDE} on each side"
            )));
        }
        if domain.iter().any(|v| !v.is_finite()) || x1 <= x0 || y1 <= y0 {
            return Err(GiloError::InvalidArgument(format!(
                "domain {x0},{y0},{x1},{y1} must be finite with x1 > x0 and y1 > y0"
            )));
        }
        let (hx, hy) = ((x1 - x0) / width as f64, (y1 - y0) / height as f64);
        if !(hx > 0.0 && hy > 0.0 && hx.is_finite() && hy.is_finite()) {
            return Err(GiloError::InvalidArgument(format!("domain {x0},{y0},{x1},{y1} gives degenerate pixels")));
        }
        Ok(Self { width, height, x0, y0, x1, y1, hx, hy })
    }

    /// The sub-frame of rows `r0..r1` (same pixels, the band's own row numbering).
    pub fn rows(&self, r0: u32, r1: u32) -> Frame {
        let y1 = if r1 == self.height { self.y1 } else { self.y0 + r1 as f64 * self.hy };
        Frame { height: r1 - r0, y0: self.y0 + r0 as f64 * self.hy, y1, ..*self }
    }

    /// The world rectangle `[x0, y0, x1, y1]` the frame was made from.
    pub fn bbox(&self) -> [f64; 4] {
        [self.x0, self.y0, self.x1, self.y1]
    }

    /// Pixel size `[hx, hy]`.
    pub fn pixel_size(&self) -> [f64; 2] {
        [self.hx, self.hy]
    }

    /// Centre of the pixel with flat index `j·W + i` (row-major, row 0 first).
    pub fn centre_of(&self, index: usize) -> [f64; 2] {
        let w = self.width as usize;
        self.pixel_centre((index % w) as u32, (index / w) as u32)
    }

    /// Continuous pixel coordinates of a world point with pixel centres at integers:
    /// `((x − x0)/hx − ½, (y − y0)/hy − ½)`.
    pub fn to_pixel(&self, p: [f64; 2]) -> [f64; 2] {
        [(p[0] - self.x0) / self.hx - 0.5, (p[1] - self.y0) / self.hy - 0.5]
    }

    /// World coordinates of the centre of pixel (i, j): `(x0 + (i+½)hx, y0 + (j+½)hy)`.
    pub fn pixel_centre(&self, i: u32, j: u32) -> [f64; 2] {
        [self.x0 + (i as f64 + 0.5) * self.hx, self.y0 + (j as f64 + 0.5) * self.hy]
    }

    /// Number of pixels `W·H`.
    pub fn pixels(&self) -> usize {
        self.width as usize * self.height as usize
    }
}

/// How a lobe is sampled at a pixel (and, for references, what a pixel's value means: the value
/// at its centre, or its average over the pixel box).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum Filter {
    /// Point sampling at the pixel centre: `Σ w N(p; μ, Σ)`.
    #[default]
    Point,
    /// Box-equivalent Gaussian pixel filter: `Σ w N(p; μ, Σ + diag(hx²/12, hy²/12))`, so lobes
    /// smaller than a pixel are never missed between pixel centres. (The filter has σ ≈ 0.29 px,
    /// so the sampled sum of a sub-pixel lobe still depends on its sub-pixel position, from
    /// ≈0.4 to ≈1.9 of its mass; point sampling can give 0.)
    Pixel,
}

impl Filter {
    /// The variance this filter adds per axis: `(hx²/12, hy²/12)` for `Pixel`, 0 for `Point`.
    pub fn added_variance(&self, frame: &Frame) -> [f64; 2] {
        match self {
            Filter::Point => [0.0, 0.0],
            Filter::Pixel => [frame.hx * frame.hx / 12.0, frame.hy * frame.hy / 12.0],
        }
    }
}

impl FromStr for Filter {
    type Err = GiloError;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "point" => Ok(Filter::Point),
            "pixel" => Ok(Filter::Pixel),
            other => Err(GiloError::InvalidArgument(format!("unknown filter '{other}' (expected point or pixel)"))),
        }
    }
}

impl std::fmt::Display for Filter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Filter::Point => "point",
            Filter::Pixel => "pixel",
        })
    }
}
