//! gilo-prt: precomputed radiance transfer for diffuse meshes (the paper's §5.2), parts 1 and 2.
//!
//! - [`scene`]: the mesh, an optional ground plane, albedos, the BVH and seam groups, with a
//!   hash that every file records; the built-in `plane-occluders` scene.
//! - [`texels`]: the R×R equal-area octahedral texels and their clamped cosines.
//! - [`transport`]: per-vertex transport `T_v` over the texels, direct and interreflected
//!   (Sloan 2002), as a shardable [`gilo_core::io::ReferenceSet`].
//! - [`envfit`]: environment maps fitted as energy-true 2D mixtures over the octahedral square.
//! - [`envsample`], [`reference`]: the Monte Carlo ground truth under the full-resolution map
//!   (luminance importance sampling with MIS), with its standard error.
//! - [`sh`], [`haar`], [`gauss2d`], [`operator`]: the baselines (SH, Haar top-K, per-vertex
//!   2D Gaussians), their projection, files and relighting.
//! - [`streams`]: the per-vertex seeded random streams; [`synthetic_env`]: unseen test maps.
//! - [`csv`]: the per-vertex CSV interface; [`lightmap`]: per-vertex results baked into an atlas.
//! - [`charts`], [`kernel_fit`], [`kernel`]: the 4D transport kernel of each lightmap chart,
//!   fitted from direction and vertex slices, and relit in closed form with a merged splat.

pub mod charts;
pub mod csv;
pub mod envfit;
pub mod envsample;
pub mod gauss2d;
pub mod haar;
pub mod kernel;
pub mod kernel_fit;
pub mod lightmap;
pub mod operator;
pub mod reference;
pub mod scene;
pub mod sh;
pub mod streams;
pub mod synthetic_env;
pub mod texels;
pub mod transport;

pub use operator::{Method, Operator};
pub use scene::{PrtScene, SceneOptions};
pub use transport::{Transport, TransportOptions};
