//! A z-buffered CPU triangle rasteriser (the reference renderer): a mesh seen through a
//! [`Camera`], shaded with per-vertex colours or a per-texel lightmap looked up bilinearly at
//! the atlas UVs, into a linear RGB f32 [`Image`].
//!
//! Each pixel is sampled once at its centre (the camera's pixel convention). Triangles are
//! two-sided, clipped against the near plane `z = near` in camera space, and interpolated
//! perspective-correctly (`1/z` and `b_k/z` are linear in screen space). The nearest surface
//! wins; on an exact depth tie the earlier triangle stays. Rows are rendered in parallel bands
//! that each draw their triangles in mesh order, so the output is the same bits on any thread
//! count.

use crate::camera::Camera;
use crate::mesh::{DEFAULT_ALBEDO, Mesh};
use crate::tri2d::{bounds, centre_range, covering_weights};
use gilo_core::{GiloError, Result};
use gilo_image::Image;
use glam::Vec3;
use rayon::prelude::*;

/// A linear lightmap to look up: an [`Image`] of 1 (grey), 3 (RGB) or 4 (RGB and an ignored
/// alpha) channels, texel (i, j) centred at `((i + ½)/W, (j + ½)/H)` in UV (the
/// [`crate::uv_raster`] convention).
#[derive(Debug, Clone, Copy)]
pub struct Lightmap<'a> {
    image: &'a Image,
}

impl<'a> Lightmap<'a> {
    /// Checks the image: non-empty, 1, 3 or 4 channels, `W H C` samples, all finite.
    pub fn new(image: &'a Image) -> Result<Self> {
        let (w, h, c) = (image.width as usize, image.height as usize, image.channels);
        if w == 0 || h == 0 || ![1, 3, 4].contains(&c) || image.data.len() != w * h * c {
            return Err(GiloError::Dimension(format!(
                "a lightmap needs 1, 3 or 4 channels over W·H texels: {w}x{h}x{c} with {} samples",
                image.data.len()
            )));
        }
        if !image.data.iter().all(|x| x.is_finite()) {
            return Err(GiloError::NonFinite("a lightmap texel is not finite".into()));
        }
        Ok(Lightmap { image })
    }

    /// The bilinear lookup at `(u, v)`: the four texels around `(uW − ½, vH − ½)`, weighted by
    /// their distance, indices clamped to the edge; grey maps to RGB.
    pub fn bilinear(&self, uv: [f32; 2]) -> [f32; 3] {
        let img = self.image;
        let (w, h) = (img.width as i64, img.height as i64);
        let (x, y) = (uv[0] * img.width as f32 - 0.5, uv[1] * img.height as f32 - 0.5);
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let texel = |i: i64, j: i64| {
            let k = img.channels * (j.clamp(0, h - 1) * w + i.clamp(0, w - 1)) as usize;
            if img.channels == 1 { [img.data[k]; 3] } else { [img.data[k], img.data[k + 1], img.data[k + 2]] }
        };
        let (i, j) = (x0 as i64, y0 as i64);
        let [a, b, c, d] = [texel(i, j), texel(i + 1, j), texel(i, j + 1), texel(i + 1, j + 1)];
        std::array::from_fn(|k| (1.0 - fy) * ((1.0 - fx) * a[k] + fx * b[k]) + fy * ((1.0 - fx) * c[k] + fx * d[k]))
    }
}

/// How the rasteriser colours a surface point.
#[derive(Debug, Clone, Copy)]
pub enum Shading<'a> {
    /// One linear RGB colour per mesh vertex, interpolated.
    VertexColours(&'a [[f32; 3]]),
    /// The lightmap, looked up at the mesh's interpolated UVs (its atlas).
    Lightmap(Lightmap<'a>),
}

/// A rendered image.
#[derive(Debug, Clone, PartialEq)]
pub struct Rendered {
    /// Linear RGB (3 channels), row 0 at the top; the background where no triangle is seen.
    pub image: Image,
    /// The camera-space depth `z` of the visible surface per pixel, `+∞` where none.
    pub depth: Vec<f32>,
}

/// A triangle after near-plane clipping, in pixel coordinates.
struct ScreenTriangle {
    /// The mesh triangle it came from.
    triangle: u32,
    /// Pixel coordinates of the corners.
    xy: [[f64; 2]; 3],
    /// `1/z` at the corners.
    inv_z: [f64; 3],
    /// The corners' barycentric weights in the mesh triangle.
    source: [[f64; 3]; 3],
}

/// Rows per parallel band.
const BAND_ROWS: u32 = 8;

/// Renders `mesh` through `camera` into a `width × height` image; `background` fills the
/// pixels no triangle covers. Errors when the shading does not fit the mesh (a colour per
/// vertex, or UVs for a lightmap) or the image size is zero.
pub fn render(
    mesh: &Mesh,
    camera: &Camera,
    width: u32,
    height: u32,
    shading: Shading<'_>,
    background: [f32; 3],
) -> Result<Rendered> {
    if width == 0 || height == 0 {
        return Err(GiloError::InvalidArgument(format!("image size {width}x{height}")));
    }
    mesh.validate()?;
    check_shading(mesh, &shading)?;
    let (lo, hi) = mesh.bounds();
    let extent = (Vec3::from(hi) - Vec3::from(lo)).length().max(f32::MIN_POSITIVE);
    let near = 1e-4 * extent;
    let camera_space: Vec<Vec3> = mesh.positions.iter().map(|&p| camera.to_camera(p)).collect();
    let mut screen = Vec::new();
    for (t, tri) in mesh.triangles.iter().enumerate() {
        clip_near(tri.map(|i| camera_space[i as usize]), near, |corners| {
            let projected = corners.map(|(c, _)| camera.project(c, width, height).map(f64::from));
            screen.push(ScreenTriangle {
                triangle: t as u32,
                xy: projected,
                inv_z: corners.map(|(c, _)| 1.0 / c.z as f64),
                source: corners.map(|(_, b)| b),
            });
        });
    }
    // Bin the triangles by band, in mesh order.
    let bands = height.div_ceil(BAND_ROWS) as usize;
    let mut binned: Vec<Vec<u32>> = vec![Vec::new(); bands];
    for (s, tri) in screen.iter().enumerate() {
        let (lo, hi) = bounds(&tri.xy);
        let (first, last) = centre_range(lo[1], hi[1], height);
        if first <= last {
            for band in (first as u32 / BAND_ROWS)..=(last as u32 / BAND_ROWS) {
                binned[band as usize].push(s as u32);
            }
        }
    }
    let rows: Vec<(Vec<f32>, Vec<f32>)> = binned
        .par_iter()
        .enumerate()
        .map(|(band, list)| {
            let y0 = band as u32 * BAND_ROWS;
            let y1 = (y0 + BAND_ROWS).min(height);
            draw_band(mesh, &screen, list, shading, width, (y0, y1), background)
        })
        .collect();
    let (mut rgb, mut depth) = (Vec::with_capacity(3 * (width * height) as usize), Vec::new());
    for (c, d) in rows {
        rgb.extend(c);
        depth.extend(d);
    }
    Ok(Rendered { image: Image::from_data(width, height, 3, rgb)?, depth })
}

/// Draws rows `y0..y1` of the image from the listed screen triangles.
fn draw_band(
    mesh: &Mesh,
    screen: &[ScreenTriangle],
    list: &[u32],
    shading: Shading<'_>,
    width: u32,
    (y0, y1): (u32, u32),
    background: [f32; 3],
) -> (Vec<f32>, Vec<f32>) {
    let n = ((y1 - y0) * width) as usize;
    let mut depth = vec![f32::INFINITY; n];
    let mut rgb: Vec<f32> = background.repeat(n);
    for &s in list {
        let tri = &screen[s as usize];
        let (lo, hi) = bounds(&tri.xy);
        let (i0, i1) = centre_range(lo[0], hi[0], width);
        let (j0, j1) = centre_range(lo[1], hi[1], y1);
        for j in j0.max(y0 as i64)..=j1 {
            for i in i0..=i1 {
                let Some(w) = covering_weights(&tri.xy, [i as f64 + 0.5, j as f64 + 0.5]) else { continue };
                let inv_z: f64 = (0..3).map(|k| w[k] * tri.inv_z[k]).sum();
                let z = (1.0 / inv_z) as f32;
                let pixel = (j as u32 - y0) as usize * width as usize + i as usize;
                if z.is_nan() || z >= depth[pixel] {
                    continue;
                }
                depth[pixel] = z;
                let b: [f64; 3] = std::array::from_fn(|m| {
                    (0..3).map(|k| w[k] * tri.inv_z[k] * tri.source[k][m]).sum::<f64>() / inv_z
                });
                let colour = shade(mesh, tri.triangle, b.map(|x| x as f32), shading);
                rgb[3 * pixel..3 * pixel + 3].copy_from_slice(&colour);
            }
        }
    }
    (rgb, depth)
}

/// The colour at barycentric `b` of mesh triangle `t`.
fn shade(mesh: &Mesh, t: u32, b: [f32; 3], shading: Shading<'_>) -> [f32; 3] {
    let tri = mesh.triangles[t as usize];
    let mix = |at: &dyn Fn(usize) -> [f32; 3]| -> [f32; 3] {
        std::array::from_fn(|c| (0..3).map(|k| b[k] * at(tri[k] as usize)[c]).sum())
    };
    match shading {
        Shading::VertexColours(colours) => mix(&|v| colours[v]),
        Shading::Lightmap(map) => {
            let uvs = mesh.uvs.as_deref().unwrap_or_default();
            let uv = mix(&|v| [uvs[v][0], uvs[v][1], 0.0]);
            map.bilinear([uv[0], uv[1]])
        }
    }
}

/// Checks that the shading's data fit the mesh.
fn check_shading(mesh: &Mesh, shading: &Shading<'_>) -> Result<()> {
    let n = mesh.positions.len();
    match shading {
        Shading::VertexColours(c) if c.len() != n => {
            Err(GiloError::Dimension(format!("{} vertex colours for {n} vertices", c.len())))
        }
        Shading::Lightmap(_) if mesh.uvs.is_none() => {
            Err(GiloError::Format("the mesh has no texture coordinates for a lightmap (make an atlas first)".into()))
        }
        Shading::VertexColours(c) if !c.iter().flatten().all(|x| x.is_finite()) => {
            Err(GiloError::NonFinite("a vertex colour is not finite".into()))
        }
        _ => Ok(()),
    }
}

/// Clips a camera-space triangle against `z ≥ near` (Sutherland–Hodgman on one plane) and
/// hands each resulting triangle (0, 1 or 2 of them) to `emit`, every corner with its
/// barycentric weights in the original triangle.
fn clip_near(corners: [Vec3; 3], near: f32, mut emit: impl FnMut([(Vec3, [f64; 3]); 3])) {
    let unit = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let mut polygon: Vec<(Vec3, [f64; 3])> = Vec::with_capacity(4);
    for k in 0..3 {
        let (a, b) = ((corners[k], unit[k]), (corners[(k + 1) % 3], unit[(k + 1) % 3]));
        let (inside_a, inside_b) = (a.0.z >= near, b.0.z >= near);
        if inside_a {
            polygon.push(a);
        }
        if inside_a != inside_b {
            let s = (near - a.0.z) / (b.0.z - a.0.z);
            let p = a.0 + s * (b.0 - a.0);
            let w = std::array::from_fn(|m| a.1[m] + s as f64 * (b.1[m] - a.1[m]));
            polygon.push((Vec3::new(p.x, p.y, near), w));
        }
    }
    for k in 1..polygon.len().saturating_sub(1) {
        emit([polygon[0], polygon[k], polygon[k + 1]]);
    }
}

/// Per-vertex colours for a preview without a lightmap: the albedo (or [`DEFAULT_ALBEDO`])
/// times a headlight term, `albedo · (0.2 + 0.8 |n · ω|)` with `ω` the unit direction from
/// the vertex to the eye.
pub fn headlight_colours(mesh: &Mesh, eye: [f32; 3]) -> Vec<[f32; 3]> {
    (0..mesh.positions.len())
        .map(|v| {
            let to_eye = (Vec3::from(eye) - Vec3::from(mesh.positions[v])).normalize_or_zero();
            let light = 0.2 + 0.8 * Vec3::from(mesh.normals[v]).dot(to_eye).abs();
            let albedo = mesh.albedo.as_ref().map_or(DEFAULT_ALBEDO, |a| a[v]);
            albedo.map(|a| a * light)
        })
        .collect()
}
