//! Rasterisation of triangles in UV space at a lightmap's resolution, and dilation of a
//! lightmap across chart borders.
//!
//! **Texel convention (an interface).** Texel (i, j) of a W×H lightmap, row j stored j-th
//! (row 0 first, at v = 0), has its centre at `(u, v) = ((i + ½)/W, (j + ½)/H)`. A texel
//! belongs to the triangle whose UV triangle contains its centre; a centre exactly on a shared
//! edge goes to one triangle only (a top-left rule on a canonical orientation of each edge, so
//! the two neighbours agree bit for bit). The barycentric weights `(b0, b1, b2)` of the centre,
//! `Σ b_k = 1`, interpolate per-vertex values: `f(texel) = Σ b_k f(v_k)`, exact for any
//! function linear in UV over the triangle.

use crate::mesh::Mesh;
use crate::tri2d::{bounds, centre_range, covering_weights};
use gilo_core::{GiloError, Result};
use gilo_image::Image;
use glam::Vec3;

/// The centre of texel `(i, j)` of a `width × height` lightmap in UV: `((i+½)/W, (j+½)/H)`.
pub fn texel_centre(i: u32, j: u32, width: u32, height: u32) -> [f64; 2] {
    [(i as f64 + 0.5) / width as f64, (j as f64 + 0.5) / height as f64]
}

/// Which triangle covers each texel centre, with the centre's barycentric weights.
#[derive(Debug, Clone, PartialEq)]
pub struct UvRaster {
    /// Width in texels.
    pub width: u32,
    /// Height in texels.
    pub height: u32,
    /// Per texel (row-major, row 0 first), the covering triangle, if any.
    pub triangle: Vec<Option<u32>>,
    /// Per texel, the barycentric weights of its centre in its triangle (zero where empty).
    pub barycentric: Vec<[f32; 3]>,
}

impl UvRaster {
    /// Rasterises `triangles` (indexing `uvs`) at `width × height`. Triangles of zero UV area
    /// cover nothing; where triangles overlap, the later one wins.
    pub fn new(uvs: &[[f32; 2]], triangles: &[[u32; 3]], width: u32, height: u32) -> Result<Self> {
        if width == 0 || height == 0 {
            return Err(GiloError::InvalidArgument(format!("lightmap resolution {width}x{height}")));
        }
        let texels = width as usize * height as usize;
        let mut raster = UvRaster { width, height, triangle: vec![None; texels], barycentric: vec![[0.0; 3]; texels] };
        for (t, tri) in triangles.iter().enumerate() {
            let corner = |k: usize| {
                let uv = uvs.get(tri[k] as usize).filter(|uv| uv.iter().all(|x| x.is_finite()));
                uv.map(|uv| [uv[0] as f64 * width as f64, uv[1] as f64 * height as f64])
            };
            let (Some(a), Some(b), Some(c)) = (corner(0), corner(1), corner(2)) else {
                return Err(GiloError::Format(format!("triangle {t} has a bad index or a non-finite UV")));
            };
            raster.cover(t as u32, [a, b, c]);
        }
        Ok(raster)
    }

    /// Marks the texel centres inside one triangle (corners in texel units).
    fn cover(&mut self, t: u32, corners: [[f64; 2]; 3]) {
        let (lo, hi) = bounds(&corners);
        let ((i0, i1), (j0, j1)) = (centre_range(lo[0], hi[0], self.width), centre_range(lo[1], hi[1], self.height));
        for j in j0..=j1 {
            for i in i0..=i1 {
                if let Some(w) = covering_weights(&corners, [i as f64 + 0.5, j as f64 + 0.5]) {
                    let texel = j as usize * self.width as usize + i as usize;
                    self.triangle[texel] = Some(t);
                    self.barycentric[texel] = w.map(|x| x as f32);
                }
            }
        }
    }

    /// A lightmap of per-vertex values: an [`Image`] of C channels holding
    /// [`UvRaster::interpolate`]'s texels (C in 1..=4).
    pub fn lightmap<const C: usize>(&self, triangles: &[[u32; 3]], values: &[[f32; C]]) -> Result<Image> {
        let texels = self.interpolate(triangles, values)?;
        Image::from_data(self.width, self.height, C, texels.as_flattened().to_vec())
    }

    /// Interpolates per-vertex values into the texels (`Σ b_k f(v_k)`; zero where empty).
    /// `triangles` are the rasterised ones; an error when they or `values` do not fit.
    pub fn interpolate<const C: usize>(&self, triangles: &[[u32; 3]], values: &[[f32; C]]) -> Result<Vec<[f32; C]>> {
        let fits =
            |t: &u32| triangles.get(*t as usize).is_some_and(|tri| tri.iter().all(|&v| (v as usize) < values.len()));
        if !self.triangle.iter().flatten().all(fits) {
            return Err(GiloError::Dimension(format!(
                "{} triangles and {} vertex values do not fit the rasterised mesh",
                triangles.len(),
                values.len()
            )));
        }
        Ok(self
            .triangle
            .iter()
            .zip(&self.barycentric)
            .map(|(t, b)| {
                let Some(t) = t else { return [0.0; C] };
                let tri = triangles[*t as usize];
                std::array::from_fn(|c| (0..3).map(|k| b[k] * values[tri[k] as usize][c]).sum())
            })
            .collect())
    }

    /// The world position of each texel's centre (zero where empty).
    pub fn positions(&self, mesh: &Mesh) -> Result<Vec<[f32; 3]>> {
        self.interpolate(&mesh.triangles, &mesh.positions)
    }

    /// The unit shading normal at each texel's centre (zero where empty).
    pub fn normals(&self, mesh: &Mesh) -> Result<Vec<[f32; 3]>> {
        let mut n = self.interpolate(&mesh.triangles, &mesh.normals)?;
        for (v, t) in n.iter_mut().zip(&self.triangle) {
            if t.is_some() {
                *v = Vec3::from(*v).normalize_or(Vec3::Y).to_array();
            }
        }
        Ok(n)
    }

    /// The chart of each covered texel, from one chart id per rasterised triangle.
    pub fn chart_mask(&self, charts: &[u32]) -> Result<Vec<Option<u32>>> {
        self.triangle
            .iter()
            .map(|t| match t {
                None => Ok(None),
                Some(t) => charts.get(*t as usize).map(|&c| Some(c)).ok_or_else(|| {
                    GiloError::Dimension(format!("{} chart ids for the rasterised triangles", charts.len()))
                }),
            })
            .collect()
    }
}

/// Dilates a lightmap across chart borders, `steps` times: each step, every empty texel with
/// filled 8-neighbours takes the chart that most of them belong to (ties: the lower chart id)
/// and the mean of that chart's neighbouring values. Filled texels are never changed, so a
/// bilinear lookup inside a chart reads only that chart's values. `mask` holds the chart of
/// each texel of `lightmap` (row-major; an error if it differs in size) and gains the dilated
/// texels.
pub fn dilate(lightmap: &mut Image, mask: &mut [Option<u32>], steps: u32) -> Result<()> {
    let (w, h, c) = (lightmap.width as i64, lightmap.height as i64, lightmap.channels);
    if mask.len() != (w * h) as usize || lightmap.data.len() != mask.len() * c {
        return Err(GiloError::Dimension(format!(
            "a {w}x{h}x{c} lightmap with {} samples and a mask of {} texels",
            lightmap.data.len(),
            mask.len()
        )));
    }
    for _ in 0..steps {
        let before = mask.to_vec();
        let mut grew = false;
        for j in 0..h {
            for i in 0..w {
                let texel = (j * w + i) as usize;
                if before[texel].is_some() {
                    continue;
                }
                let neighbours: Vec<(u32, usize)> = (-1..=1)
                    .flat_map(|dj| (-1..=1).map(move |di| (i + di, j + dj)))
                    .filter(|&(x, y)| (0..w).contains(&x) && (0..h).contains(&y))
                    .filter_map(|(x, y)| before[(y * w + x) as usize].map(|chart| (chart, (y * w + x) as usize)))
                    .collect();
                let Some(chart) = majority_chart(&neighbours) else { continue };
                let from: Vec<usize> = neighbours.iter().filter(|n| n.0 == chart).map(|n| n.1).collect();
                for k in 0..c {
                    let sum: f32 = from.iter().map(|&t| lightmap.data[t * c + k]).sum();
                    lightmap.data[texel * c + k] = sum / from.len() as f32;
                }
                mask[texel] = Some(chart);
                grew = true;
            }
        }
        if !grew {
            break;
        }
    }
    Ok(())
}

/// The chart most of `neighbours` belong to, the lower id on a tie.
fn majority_chart(neighbours: &[(u32, usize)]) -> Option<u32> {
    let count = |c: u32| neighbours.iter().filter(|n| n.0 == c).count();
    neighbours.iter().map(|n| n.0).min_by(|&a, &b| count(b).cmp(&count(a)).then(a.cmp(&b)))
}
