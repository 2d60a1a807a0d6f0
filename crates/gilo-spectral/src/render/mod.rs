//! A spectral path tracer with fluorescent materials (the paper's §6.1, Figs. 25–27), on
//! gilo-scene's meshes, BVH rays, camera and sampling.
//!
//! - [`scene`], [`shapes`], [`spectrum`], [`upsample`]: the scene file and what it builds.
//! - [`material`]: operators, emissions and the CMFs in the forms the estimators read.
//! - [`integrator`], [`film`]: next-event estimation with MIS, Russian roulette, tiles.
//! - [`estimator`]: the spectral estimators — [`hwss`] (the baseline), [`closed_form`] (BWD,
//!   FWD, and both with stochastic summation), [`reference`] (dense, no wavelength noise).
//! - [`wavelengths`]: pbrt-v4's visible-wavelength sampling.
//! - [`shipped`]: the two scenes of the demo, embedded.
//! - [`compare`]: equal-time colour error against the reference, and time against depth.

pub mod closed_form;
pub mod compare;
pub mod estimator;
pub mod film;
pub mod hwss;
pub mod integrator;
pub mod material;
pub mod reference;
pub mod scene;
pub mod shapes;
pub mod shipped;
pub mod spectrum;
pub mod upsample;
pub mod wavelengths;
