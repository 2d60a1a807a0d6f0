//! gilo-scene: what the mesh pipelines (PRT, spectral path tracing) share below them:
//! triangle meshes from OBJ, zstd-compressed OBJ and glTF/GLB ([`mesh`]), and closest-hit and
//! occlusion ray queries over an obvhs BVH with a watertight triangle test ([`rays`]), the
//! equal-area octahedral and equirectangular direction conventions ([`directions`]), environment
//! maps in either layout with resampling that conserves `∫L dω` ([`envmap`]), and seeded
//! direction sampling ([`sampling`]).

pub mod directions;
pub mod envmap;
pub mod mesh;
pub mod rays;
pub mod sampling;

pub use envmap::{EnvMap, Layout};
pub use mesh::Mesh;
pub use rays::{Hit, PreparedRay, RayScene};
