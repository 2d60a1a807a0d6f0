//! The lightmap-atlas validator: every triangle has positive UV area, and the charts, rasterised
//! conservatively at the atlas resolution, neither share a texel nor come closer than the
//! padding.
//!
//! Conventions: texel (i, j) of a W×H atlas is the closed square `[i/W, (i+1)/W] × [j/H, (j+1)/H]`
//! of UV space (row j grows with v). A triangle covers, conservatively, every texel whose square
//! it touches (a 2D separating-axis test on the texel's box and the triangle's three edges). Two
//! charts meet the padding `p` when every texel of one is more than `p` texels from every texel
//! of the other in the max norm, i.e. at least `p` empty texels lie between them in every
//! direction.

use crate::tri2d::{bounds, signed_doubled_area};
use gilo_core::{GiloError, Result};

/// What a passing check measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AtlasCheck {
    /// Texels touched by some chart (conservative coverage).
    pub covered_texels: usize,
    /// Texel utilisation: the UV area of all triangles over the atlas area, `Σ area_uv / 1`.
    pub utilisation: f64,
}

/// A chart id marking a texel that no chart touches.
const EMPTY: u32 = u32::MAX;

/// Checks a lightmap atlas: `uvs` per vertex in `[0, 1]²`, `triangles` indexing them, `charts`
/// one chart id per triangle, at a `width × height` resolution with at least `padding` empty
/// texels between different charts. The first violation found is the error.
pub fn check_atlas(
    uvs: &[[f32; 2]],
    triangles: &[[u32; 3]],
    charts: &[u32],
    width: u32,
    height: u32,
    padding: u32,
) -> Result<AtlasCheck> {
    if charts.len() != triangles.len() {
        return Err(GiloError::Dimension(format!("{} chart ids for {} triangles", charts.len(), triangles.len())));
    }
    if width == 0 || height == 0 {
        return Err(GiloError::InvalidArgument(format!("atlas resolution {width}x{height}")));
    }
    let mut owner = vec![EMPTY; width as usize * height as usize];
    let mut area = 0.0;
    for (t, tri) in triangles.iter().enumerate() {
        let corners = texel_corners(uvs, tri, width, height)
            .ok_or_else(|| GiloError::Format(format!("triangle {t} has a UV outside [0, 1]² or a bad index")))?;
        let doubled = signed_doubled_area(&corners);
        if doubled == 0.0 {
            return Err(GiloError::Format(format!("triangle {t} has zero UV area")));
        }
        area += doubled.abs() / 2.0 / (width as f64 * height as f64);
        let chart = charts[t];
        for (i, j) in conservative_texels(&corners, width, height) {
            let slot = &mut owner[j as usize * width as usize + i as usize];
            if *slot != EMPTY && *slot != chart {
                return Err(GiloError::Format(format!("charts {} and {chart} both cover texel ({i}, {j})", *slot)));
            }
            *slot = chart;
        }
    }
    check_padding(&owner, width, height, padding)?;
    Ok(AtlasCheck { covered_texels: owner.iter().filter(|&&c| c != EMPTY).count(), utilisation: area })
}

/// The corners of a triangle in texel units (`u·W`, `v·H`), or `None` when an index is out of
/// range or a UV is not finite or outside `[0, 1]`.
fn texel_corners(uvs: &[[f32; 2]], tri: &[u32; 3], width: u32, height: u32) -> Option<[[f64; 2]; 3]> {
    let mut out = [[0.0; 2]; 3];
    for (k, &v) in tri.iter().enumerate() {
        let [u, w] = *uvs.get(v as usize)?;
        if !((0.0..=1.0).contains(&u) && (0.0..=1.0).contains(&w)) {
            return None;
        }
        out[k] = [u as f64 * width as f64, w as f64 * height as f64];
    }
    Some(out)
}

/// The texels whose closed squares a triangle (in texel units) touches.
fn conservative_texels(c: &[[f64; 2]; 3], width: u32, height: u32) -> impl Iterator<Item = (u32, u32)> {
    let (lo, hi) = bounds(c);
    // Texel i touches [lo, hi] when i ≤ hi and i + 1 ≥ lo.
    let first = |x: f64, n: u32| (x.ceil() - 1.0).clamp(0.0, n as f64 - 1.0) as u32;
    let last = |x: f64, n: u32| x.floor().clamp(0.0, n as f64 - 1.0) as u32;
    let (i0, i1, j0, j1) = (first(lo[0], width), last(hi[0], width), first(lo[1], height), last(hi[1], height));
    // Inward edge normals: the inside is where every edge function is ≥ 0.
    let orient = signed_doubled_area(c).signum();
    let edges = [0, 1, 2].map(|k| {
        let (a, b) = (c[k], c[(k + 1) % 3]);
        ([orient * (a[1] - b[1]), orient * (b[0] - a[0])], a)
    });
    (j0..=j1).flat_map(move |j| (i0..=i1).map(move |i| (i, j))).filter(move |&(i, j)| {
        // Separating axis along each edge normal: the box lies wholly outside an edge when its
        // corner furthest along the inward normal is still outside.
        edges.iter().all(|&(n, a)| {
            let x = i as f64 + if n[0] >= 0.0 { 1.0 } else { 0.0 };
            let y = j as f64 + if n[1] >= 0.0 { 1.0 } else { 0.0 };
            n[0] * (x - a[0]) + n[1] * (y - a[1]) >= 0.0
        })
    })
}

/// Checks that no texel owned by one chart has a texel of another chart within `padding` texels
/// (max norm).
fn check_padding(owner: &[u32], width: u32, height: u32, padding: u32) -> Result<()> {
    let (w, h, p) = (width as i64, height as i64, padding as i64);
    for j in 0..h {
        for i in 0..w {
            let chart = owner[(j * w + i) as usize];
            if chart == EMPTY {
                continue;
            }
            // Looking forward only (later rows, or this row to the right) visits every pair once.
            for dj in 0..=p {
                for di in -p..=p {
                    if dj == 0 && di <= 0 {
                        continue;
                    }
                    let (x, y) = (i + di, j + dj);
                    if x < 0 || x >= w || y >= h {
                        continue;
                    }
                    let other = owner[(y * w + x) as usize];
                    if other != EMPTY && other != chart {
                        return Err(GiloError::Format(format!(
                            "charts {chart} and {other} are closer than {padding} texels at ({i}, {j}) and ({x}, {y})"
                        )));
                    }
                }
            }
        }
    }
    Ok(())
}
