//! gilo-fit: fitting N-d Gaussian mixtures through 2D slices (the precompute phase of every
//! pipeline), with every backward pass written by hand and checked by finite differences.

pub mod adam;
pub mod loss;
pub mod merge;
pub mod params;
pub mod slice;
pub mod density;
pub mod init;
pub mod slicer;
pub mod tone;
pub mod report;
pub mod fit;
pub mod quality;
