//! gilo-core: closed-form N-d Gaussian operator algebra in f64 (MATH.md §1–§6, §8).
//!
//! A [`Mixture`] is `f(z) = Σ w_k N(z; μ_k, Σ_k)` with normalised Gaussians, dimension 1..=8 and
//! C ≥ 1 weight channels. A kernel `K(x, y)` is a mixture whose first `out_dim` coordinates are
//! the output `x`. The operations in [`ops`] are exact; [`cull`] drops negligible pairs with a
//! recorded bound on the L1 error, and [`io`] reads and writes JSON and safetensors files.
//! [`quadrature`] holds the Gauss–Legendre references the closed forms are tested against, and
//! [`synthetic`] the seeded generator and random mixtures of tests and benches.

pub mod cull;
pub mod error;
pub mod hybrid;
pub mod io;
pub mod linalg;
pub mod mixture;
pub mod ops;
mod pairwise;
pub mod quadrature;
pub mod reference;
pub mod small;
pub mod stochastic;
pub mod synthetic;

pub use cull::{CullPolicy, CullStats};
pub use error::{GiloError, Result};
pub use mixture::{Evaluator, Lobe, Mixture};
