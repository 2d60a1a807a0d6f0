//! Per-vertex results interpolated into a lightmap: the scene mesh (with its ground, which
//! uvunwrap gives charts of its own) gets an N×N atlas ([`Atlas::new`]: its own UVs when they
//! form one, else generated), each atlas vertex takes the value of the scene vertex with its
//! position and normal (a generated atlas splits vertices only along chart seams, and the
//! copies of a seam share their value, see [`crate::scene`]), the texels are interpolated
//! barycentrically ([`UvRaster`]) and dilated [`DILATION`] texels across chart borders.

use crate::scene::PrtScene;
use gilo_core::{GiloError, Result};
use gilo_image::Image;
use gilo_scene::Mesh;
use gilo_scene::atlas::Atlas;
use gilo_scene::uv_raster::{UvRaster, dilate};
use std::collections::HashMap;

/// Dilation steps across chart borders (the atlas keeps at least 2 empty texels between charts).
pub const DILATION: u32 = 2;

/// The N×N RGB lightmap of per-vertex `rgb` over `scene`, and the atlas mesh whose UVs index it.
pub fn bake_lightmap(scene: &PrtScene, rgb: &[[f64; 3]], res: u32) -> Result<(Image, Mesh)> {
    let mesh = scene.mesh();
    if rgb.len() != mesh.positions.len() {
        return Err(GiloError::Dimension(format!("{} values for {} vertices", rgb.len(), mesh.positions.len())));
    }
    let atlas = Atlas::new(mesh, res)?;
    let key = |p: &[f32; 3], n: &[f32; 3]| [p[0], p[1], p[2], n[0], n[1], n[2]].map(f32::to_bits);
    let mut by_key: HashMap<[u32; 6], usize> = HashMap::new();
    for (v, (p, n)) in mesh.positions.iter().zip(&mesh.normals).enumerate() {
        by_key.entry(key(p, n)).or_insert(v);
    }
    let values = atlas
        .mesh
        .positions
        .iter()
        .zip(&atlas.mesh.normals)
        .map(|(p, n)| {
            by_key
                .get(&key(p, n))
                .map(|&v| rgb[v].map(|x| x as f32))
                .ok_or_else(|| GiloError::Format(format!("atlas vertex at {p:?} matches no scene vertex")))
        })
        .collect::<Result<Vec<[f32; 3]>>>()?;
    let raster = UvRaster::new(atlas.uvs(), &atlas.mesh.triangles, res, res)?;
    let mut image = raster.lightmap(&atlas.mesh.triangles, &values)?;
    let mut mask = raster.chart_mask(&atlas.charts)?;
    dilate(&mut image, &mut mask, DILATION)?;
    Ok((image, atlas.mesh))
}
