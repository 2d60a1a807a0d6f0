//! gilo-scene: what the mesh pipelines (PRT, spectral path tracing) share below them.
//!
//! - [`mesh`]: triangle meshes from OBJ, zstd-compressed OBJ and glTF/GLB; [`obj_write`]
//!   writes them back as OBJ.
//! - [`rays`]: closest-hit and occlusion ray queries over an obvhs BVH with a watertight
//!   triangle test.
//! - [`atlas`]: lightmap UV atlases (the mesh's own UVs when valid, else uvunwrap), checked by
//!   [`atlas_check`] (no shared texel, positive UV area, padding ≥ 2 texels).
//! - [`uv_raster`]: triangles rasterised in UV at a lightmap's resolution (texel (i, j) centred
//!   at `((i+½)/W, (j+½)/H)`), per-vertex values interpolated into lightmaps, and dilation
//!   across chart borders.
//! - [`camera`], [`render`]: a look-at pinhole camera (y-up) and the z-buffered CPU reference
//!   rasteriser, shading with a lightmap or per-vertex colours, bit-identical on any thread
//!   count.
//! - [`directions`], [`sampling`]: the equal-area octahedral and equirectangular direction
//!   conventions, and seeded direction sampling.
//! - [`envmap`]: environment maps in either layout, with resampling that conserves `∫L dω`.

pub mod atlas;
pub mod atlas_check;
pub mod camera;
pub mod directions;
pub mod envmap;
pub mod mesh;
pub mod obj_write;
pub mod rays;
pub mod render;
pub mod sampling;
mod tri2d;
pub mod uv_raster;

pub use atlas::Atlas;
pub use camera::Camera;
pub use envmap::{EnvMap, Layout};
pub use mesh::Mesh;
pub use rays::{Hit, PreparedRay, RayScene};
