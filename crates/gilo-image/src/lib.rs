//! gilo-image: the f32 image and patch-mask types of gilo, their files, and the one pixel-grid
//! convention every crate samples with. It depends on neither wgpu nor the fitter, so any
//! pipeline can read an environment map or write a preview without pulling in a GPU stack.
//!
//! * [`Image`]: W×H×C interleaved f32, row 0 first; [`MaskImage`]: W×H u32 patch ids.
//! * Files by extension: `.exr` (linear f32, read and write), `.hdr` (Radiance RGBE, read),
//!   `.png` (sRGB preview on write, sRGB → linear on read; indexed/grey masks via
//!   [`read_mask_png`]). Writes go through [`gilo_core::io::AtomicFile`] (temporary sibling,
//!   fsync, rename), so a failed or interrupted write never leaves a half-written file.
//! * [`Frame`]: the pixel grid over a world rectangle, pixel (i, j) at
//!   `(x0 + (i+½)hx, y0 + (j+½)hy)`; [`Filter`]: point or box-equivalent pixel footprint.
//!
//! * [`metrics`]: MSE, PSNR, relative L2 and norm ratios, over all pixels or a mask.
//!
//! Errors name the file (`path: problem`).

pub mod colormap;
mod exr_io;
mod grid;
mod hdr_io;
mod image;
pub mod metrics;
mod png_io;

pub use grid::{Filter, Frame, MAX_SIDE};
pub use image::{Image, MaskImage};
pub use png_io::read_mask_png;
