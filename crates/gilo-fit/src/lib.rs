//! gilo-fit: fitting N-d Gaussian mixtures through 2D slices (the precompute phase of every
//! pipeline), with every backward pass written by hand and checked by finite differences.

pub mod adam;
pub mod curve;
pub mod density;
pub mod fit;
pub mod history;
pub mod init;
pub mod loss;
pub mod merge;
pub mod params;
pub mod quality;
pub mod slice;
pub mod slicer;
pub mod tone;
pub mod weights;
