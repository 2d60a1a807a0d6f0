//! The lightmap atlas of a scene seen chart by chart, as the 4D transport kernel needs it
//! (the paper's §5.2: one kernel per chart, fitted under the chart's lightmap mask).
//!
//! The atlas is [`Atlas::new`] at N×N over the scene mesh, the one [`crate::lightmap`] bakes
//! into, so it is the same for every command given the scene and N. Each atlas vertex is a copy
//! of the scene vertex with its position and normal (copies along seams share their value, see
//! [`crate::scene`]). A chart keeps its atlas vertices, its covered texels with their triangle's
//! scene vertices and barycentrics, and the bounding rectangle of those texels.

use crate::scene::PrtScene;
use gilo_core::{GiloError, Result};
use gilo_scene::Mesh;
use gilo_scene::atlas::Atlas;
use gilo_scene::uv_raster::UvRaster;
use std::collections::HashMap;

/// One covered texel of a chart.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChartTexel {
    /// Column i and row j in the N×N atlas.
    pub texel: [u32; 2],
    /// The scene vertices of the triangle covering the texel centre.
    pub vertices: [u32; 3],
    /// The centre's barycentric weights in that triangle.
    pub barycentric: [f32; 3],
}

/// One chart of the atlas.
#[derive(Debug, Clone, PartialEq)]
pub struct Chart {
    /// Its atlas vertices, with UVs in `[0, 1]²` (row 0 of the atlas at v = 0).
    pub vertices: Vec<AtlasVertex>,
    /// Its covered texels, row-major.
    pub texels: Vec<ChartTexel>,
    /// The texel rectangle `[i0, j0, i1, j1)` holding every covered texel.
    pub rect: [u32; 4],
}

/// An atlas vertex: the scene vertex it copies and its lightmap UV.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AtlasVertex {
    /// The scene vertex.
    pub scene: u32,
    /// Lightmap UV.
    pub uv: [f64; 2],
}

/// The atlas split into charts.
#[derive(Debug, Clone)]
pub struct ChartAtlas {
    /// Atlas resolution N.
    pub res: u32,
    /// The charts, by atlas chart id.
    pub charts: Vec<Chart>,
    /// For each scene vertex, its chart and UV: the first atlas copy of its position and normal
    /// (seam copies share it); `None` for a vertex in no triangle of area.
    pub scene_vertices: Vec<Option<(u32, [f64; 2])>>,
    /// Chart id per texel of the N×N atlas (row-major), `None` where uncovered.
    pub texel_charts: Vec<Option<u32>>,
    /// The atlas mesh (its UVs index the lightmap).
    pub mesh: Mesh,
}

/// A vertex's identity across a mesh and its atlas: the bits of its position and normal.
fn vertex_key(p: &[f32; 3], n: &[f32; 3]) -> [u32; 6] {
    [p[0], p[1], p[2], n[0], n[1], n[2]].map(f32::to_bits)
}

/// The scene vertex each atlas vertex copies (same position and normal bits).
pub fn atlas_to_scene(scene_mesh: &Mesh, atlas_mesh: &Mesh) -> Result<Vec<usize>> {
    let key = vertex_key;
    let mut by_key: HashMap<[u32; 6], usize> = HashMap::new();
    for (v, (p, n)) in scene_mesh.positions.iter().zip(&scene_mesh.normals).enumerate() {
        by_key.entry(key(p, n)).or_insert(v);
    }
    atlas_mesh
        .positions
        .iter()
        .zip(&atlas_mesh.normals)
        .map(|(p, n)| {
            by_key
                .get(&key(p, n))
                .copied()
                .ok_or_else(|| GiloError::Format(format!("atlas vertex at {p:?} matches no scene vertex")))
        })
        .collect()
}

impl ChartAtlas {
    /// The charts of the scene's N×N atlas.
    pub fn new(scene: &PrtScene, res: u32) -> Result<Self> {
        let mesh = scene.mesh();
        let atlas = Atlas::new(mesh, res)?;
        let to_scene = atlas_to_scene(mesh, &atlas.mesh)?;
        let uvs = atlas.uvs();
        let raster = UvRaster::new(uvs, &atlas.mesh.triangles, res, res)?;
        let count = atlas.chart_count as usize;
        let mut vertex_chart: Vec<Option<u32>> = vec![None; atlas.mesh.positions.len()];
        for (t, &c) in atlas.mesh.triangles.iter().zip(&atlas.charts) {
            for &v in t {
                vertex_chart[v as usize].get_or_insert(c);
            }
        }
        let mut charts: Vec<Chart> = (0..count)
            .map(|_| Chart { vertices: Vec::new(), texels: Vec::new(), rect: [u32::MAX, u32::MAX, 0, 0] })
            .collect();
        let mut by_key: HashMap<[u32; 6], (u32, [f64; 2])> = HashMap::new();
        for (a, chart) in vertex_chart.iter().enumerate() {
            let Some(c) = *chart else { continue };
            let uv = [uvs[a][0] as f64, uvs[a][1] as f64];
            charts[c as usize].vertices.push(AtlasVertex { scene: to_scene[a] as u32, uv });
            by_key.entry(vertex_key(&atlas.mesh.positions[a], &atlas.mesh.normals[a])).or_insert((c, uv));
        }
        // Every scene vertex reads the first atlas copy of its position and normal: the copies
        // of a UV seam (which share their value) and the vertex itself alike.
        let scene_vertices =
            mesh.positions.iter().zip(&mesh.normals).map(|(p, n)| by_key.get(&vertex_key(p, n)).copied()).collect();
        let texel_charts = raster.chart_mask(&atlas.charts)?;
        for (p, (tri, bary)) in raster.triangle.iter().zip(&raster.barycentric).enumerate() {
            let Some(t) = *tri else { continue };
            let c = atlas.charts[t as usize] as usize;
            let (i, j) = ((p as u32) % res, (p as u32) / res);
            let vertices = atlas.mesh.triangles[t as usize].map(|v| to_scene[v as usize] as u32);
            let chart = &mut charts[c];
            chart.texels.push(ChartTexel { texel: [i, j], vertices, barycentric: *bary });
            let r = &mut chart.rect;
            *r = [r[0].min(i), r[1].min(j), r[2].max(i + 1), r[3].max(j + 1)];
        }
        // A chart too small to cover a texel centre still gets the texel under its first vertex,
        // so that every chart has a lightmap slice to fit.
        for chart in charts.iter_mut().filter(|c| c.texels.is_empty() && !c.vertices.is_empty()) {
            let v = chart.vertices[0];
            let [i, j] = v.uv.map(|x| ((x * res as f64).floor() as i64).clamp(0, res as i64 - 1) as u32);
            chart.texels.push(ChartTexel { texel: [i, j], vertices: [v.scene; 3], barycentric: [1.0, 0.0, 0.0] });
            chart.rect = [i, j, i + 1, j + 1];
        }
        Ok(Self { res, charts, scene_vertices, texel_charts, mesh: atlas.mesh })
    }

    /// The UV rectangle `[u0, v0, u1, v1]` of chart `c`'s texel rectangle.
    pub fn uv_rect(&self, c: usize) -> [f64; 4] {
        let n = self.res as f64;
        self.charts[c].rect.map(|x| x as f64 / n)
    }
}
