//! gilo-poisson: 2D Dirichlet problems for the Laplace equation, the reference side of the
//! precomputed Poisson-kernel pipeline (paper §5.1).
//!
//! The harmonic function `u` on a domain Ω with boundary values `g` is
//! `u(x) = ∫₀¹ P(x, z) g(z) dz`, where `z ∈ [0, 1)` is the normalised arc length of the boundary
//! ([`domain`]) and `P` is the Poisson kernel (the density of the harmonic measure).
//!
//! * [`domain`]: polylines (closed or open), JSON files, built-ins, accelerated closest point,
//!   even–odd interior test and interior masks.
//! * [`wos`]: Walk on Spheres (Muller 1956) and the Monte Carlo solver for a given `g`;
//!   [`reference`](mod@reference): the harmonic measure per pixel by WoS ([`ReferenceVolume`]), whole or
//!   sharded, and its file.
//! * [`disk`]: the closed-form Poisson integral on the unit disk.
//! * [`baselines`]: fixed-output-basis compressions of the reference at an equal number of floats
//!   (Haar top-K, K 1D Gaussians per vertex; the paper's Fig. 9).
//! * [`boundary`], [`kernel`], [`solve`]: boundary values as 1D mixtures, the 3D kernel fit, and
//!   the closed-form solve with culling and the interior mask; [`conditional`]: the same solve
//!   splatted by kernel lobe, without output lobes; [`inverse`]: boundary values from a
//!   target solution, through the differentiable solve; [`faces`]: the cut of each slit's
//!   faces in the splat; [`layer`]: the boundary layer, interpolated along the normal between g and
//!   the solve further in; [`harmonic`]: exact solutions on any
//!   domain for checking kernels; [`target`]: the kernel fit in rounds until it meets an error
//!   target on those unseen solutions, or the reference's noise forbids it; [`demo`]: the experiment of
//!   `gilo poisson demo` and of the Poisson section of `gilo demo`.

pub mod baselines;
pub mod boundary;
mod bvh;
pub mod conditional;
pub mod demo;
pub mod disk;
pub mod domain;
pub mod faces;
pub mod harmonic;
pub mod inverse;
pub mod kernel;
pub mod layer;
pub mod reference;
mod shapes;
pub mod solve;
pub mod target;
pub mod wos;

pub use domain::{Curve, Domain};
pub use reference::ReferenceVolume;
pub use wos::{WosCounts, WosOptions, WosStats};
