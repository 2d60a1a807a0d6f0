//! Lightmap UV atlases: every triangle gets a place in one `R × R` texture, grouped in charts
//! (a chart is a patch in the paper's sense) that do not overlap and keep at least
//! [`ATLAS_PADDING`] empty texels between them, with a chart id per triangle.
//!
//! [`Atlas::new`] keeps the mesh's own UVs when they already form such an atlas (their charts
//! are the UV islands: triangles joined through shared vertices), and otherwise unwraps the
//! mesh with uvunwrap 0.3 (pure Rust: chart segmentation, LSCM + ARAP parameterisation, row
//! packing). Either way the result passes [`crate::atlas_check::check_atlas`] before it is
//! returned.
//!
//! Why uvunwrap and not xatlas-rs 0.1.3 (xatlas of 2019, C++ through cc), measured at 1024² on
//! this 2-core machine: uvunwrap gave valid atlases on bunny (75k triangles: 1.2 s, 43 charts,
//! 46% of the texels) and kitchen (57k: 2.0 s, 16454 charts, 23%; 56% at 2048²). xatlas-rs's
//! bindings carry MSVC link names and do not link on Linux; called through the Itanium names it
//! took 146 s on bunny, spread both meshes over several pages (2 and 30), came closer than
//! 2 texels between charts (bunny, elephant), and gave kitchen's degenerate triangles zero UV
//! area. Row packing (`Packing::Fast`) rather than shape packing: on kitchen shape packing took
//! 42 s for the same 23%; on bunny it packs 53% instead of 46%.
//!
//! UV convention: `(u, v) ∈ [0, 1]²`, texel (i, j) of the atlas is
//! `[i/R, (i+1)/R] × [j/R, (j+1)/R]`, row j growing with v (as in [`crate::uv_raster`]).

use crate::atlas_check::{AtlasCheck, check_atlas};
use crate::mesh::Mesh;
use crate::tri2d::signed_doubled_area;
use gilo_core::{GiloError, Result};

/// The least number of empty texels between two charts of an atlas.
pub const ATLAS_PADDING: u32 = 2;

/// Where an atlas's UVs came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AtlasSource {
    /// The mesh's own texture coordinates, which already formed a valid atlas.
    MeshUvs,
    /// Unwrapped by uvunwrap.
    Generated,
}

/// A mesh whose `uvs` form a lightmap atlas at `resolution × resolution`.
#[derive(Debug, Clone)]
pub struct Atlas {
    /// The mesh, with `uvs` set to the atlas. A generated atlas splits vertices along chart
    /// seams (each copy keeps its position, normal and albedo) and leaves out the triangles of
    /// zero surface area, which cover nothing.
    pub mesh: Mesh,
    /// The chart of each triangle of `mesh`, in `0..chart_count`.
    pub charts: Vec<u32>,
    /// The number of charts.
    pub chart_count: u32,
    /// The atlas's width and height in texels.
    pub resolution: u32,
    /// Where the UVs came from.
    pub source: AtlasSource,
}

impl Atlas {
    /// The mesh's own UVs when they form a valid atlas at `resolution`, else a generated one.
    pub fn new(mesh: &Mesh, resolution: u32) -> Result<Atlas> {
        match Atlas::from_mesh_uvs(mesh, resolution) {
            Ok(atlas) => Ok(atlas),
            Err(why) => {
                tracing::info!("the mesh's own UVs are no lightmap atlas ({why}): unwrapping");
                Atlas::generate(mesh, resolution)
            }
        }
    }

    /// The mesh's own UVs as an atlas, its UV islands as charts; an error says why they fail.
    pub fn from_mesh_uvs(mesh: &Mesh, resolution: u32) -> Result<Atlas> {
        if mesh.uvs.is_none() {
            return Err(GiloError::Format("the mesh has no texture coordinates".into()));
        }
        let (charts, chart_count) = uv_islands(&mesh.triangles, mesh.positions.len());
        let atlas = Atlas { mesh: mesh.clone(), charts, chart_count, resolution, source: AtlasSource::MeshUvs };
        atlas.check()?;
        Ok(atlas)
    }

    /// Unwraps the mesh with uvunwrap into one `resolution × resolution` page (the highest
    /// texel density that fits), [`ATLAS_PADDING`] texels of padding.
    pub fn generate(mesh: &Mesh, resolution: u32) -> Result<Atlas> {
        mesh.validate()?;
        if resolution <= 4 * ATLAS_PADDING {
            return Err(GiloError::InvalidArgument(format!("atlas resolution {resolution} is too small")));
        }
        let kept: Vec<u32> = (0..mesh.triangles.len() as u32).filter(|&t| has_area(mesh, t as usize)).collect();
        let indices: Vec<u32> = kept.iter().flat_map(|&t| mesh.triangles[t as usize]).collect();
        let input = uvunwrap::MeshInput::new(&mesh.positions, &indices);
        let options = uvunwrap::Options {
            density: uvunwrap::Density::Auto { page_size: resolution },
            padding: ATLAS_PADDING,
            packing: uvunwrap::Packing::Fast,
            ..Default::default()
        };
        let start = std::time::Instant::now();
        let out = uvunwrap::generate(&[input], &options).map_err(|e| GiloError::Format(format!("uvunwrap: {e}")))?;
        if out.page_count != 1 || out.width != resolution {
            return Err(GiloError::InvalidArgument(format!(
                "the charts need {} pages of {resolution}² texels: raise the resolution",
                out.page_count
            )));
        }
        let unwrapped = &out.meshes[0];
        // uvunwrap crops the page to its used rows: v is rescaled to the full square.
        let v_scale = out.height as f32 / resolution as f32;
        let vertex = |k: usize| unwrapped.vertices[k].xref as usize;
        let n = unwrapped.vertices.len();
        let pick = |attr: &[[f32; 3]]| (0..n).map(|k| attr[vertex(k)]).collect::<Vec<_>>();
        // Slivers thinner than uvunwrap's floor (1e-6 of the bounding diagonal) get no chart
        // or no UV area: they cover no texel, and are left out.
        let mut triangles = Vec::with_capacity(kept.len());
        let mut charts = Vec::with_capacity(kept.len());
        for c in unwrapped.indices.chunks_exact(3) {
            let tri = [c[0], c[1], c[2]];
            let chart = unwrapped.vertices[c[0] as usize].chart;
            let uv = tri.map(|k| unwrapped.vertices[k as usize].uv.map(f64::from));
            if chart.is_some()
                && tri.iter().all(|&k| unwrapped.vertices[k as usize].chart == chart)
                && signed_doubled_area(&uv) != 0.0
            {
                triangles.push(tri);
                charts.extend(chart);
            }
        }
        let dropped = mesh.triangles.len() - triangles.len();
        if dropped > 0 {
            tracing::info!("{dropped} triangles of zero or sliver area are left out of the atlas");
        }
        let atlas = Atlas {
            mesh: Mesh {
                positions: pick(&mesh.positions),
                normals: pick(&mesh.normals),
                uvs: Some(unwrapped.vertices.iter().map(|v| [v.uv[0], v.uv[1] * v_scale]).collect()),
                albedo: mesh.albedo.as_deref().map(pick),
                triangles,
            },
            charts,
            chart_count: out.chart_count,
            resolution,
            source: AtlasSource::Generated,
        };
        let check = atlas.check().map_err(|e| GiloError::Format(format!("uvunwrap gave an invalid atlas: {e}")))?;
        tracing::info!(
            "atlas {resolution}²: {} charts, {:.1}% of the texels, {:.2} s",
            atlas.chart_count,
            100.0 * check.utilisation,
            start.elapsed().as_secs_f64()
        );
        Ok(atlas)
    }

    /// The atlas's UVs (one per vertex of [`Atlas::mesh`]).
    pub fn uvs(&self) -> &[[f32; 2]] {
        self.mesh.uvs.as_deref().unwrap_or_default()
    }

    /// Runs [`check_atlas`] on this atlas at its resolution with [`ATLAS_PADDING`].
    pub fn check(&self) -> Result<AtlasCheck> {
        check_atlas(self.uvs(), &self.mesh.triangles, &self.charts, self.resolution, self.resolution, ATLAS_PADDING)
    }
}

/// True when triangle `t` has non-zero surface area.
fn has_area(mesh: &Mesh, t: usize) -> bool {
    let [a, b, c] = mesh.triangle(t);
    (b - a).cross(c - a).length_squared() > 0.0
}

/// The UV islands of a mesh: triangles sharing a vertex belong to one chart (union–find).
/// Returns the chart of each triangle, numbered in order of first appearance, and their count.
fn uv_islands(triangles: &[[u32; 3]], vertices: usize) -> (Vec<u32>, u32) {
    let mut parent: Vec<u32> = (0..vertices as u32).collect();
    fn root(parent: &mut [u32], mut x: u32) -> u32 {
        while parent[x as usize] != x {
            parent[x as usize] = parent[parent[x as usize] as usize];
            x = parent[x as usize];
        }
        x
    }
    for t in triangles {
        let r = root(&mut parent, t[0]);
        for &v in &t[1..] {
            let s = root(&mut parent, v);
            parent[s as usize] = r;
        }
    }
    let mut number = std::collections::HashMap::new();
    let charts = triangles
        .iter()
        .map(|t| {
            let next = number.len() as u32;
            *number.entry(root(&mut parent, t[0])).or_insert(next)
        })
        .collect();
    (charts, number.len() as u32)
}
