//! The shapes of a scene file as triangle meshes: a mesh file (OBJ/glTF through gilo-scene)
//! scaled, turned about +y and moved, or a built-in quad or sphere.

use gilo_core::{GiloError, Result};
use gilo_scene::mesh::Mesh;
use glam::Vec3;
use serde::Deserialize;
use std::path::Path;

/// Segments around a built-in sphere (rings are half as many).
pub const SPHERE_SEGMENTS: u32 = 32;

/// A parallelogram `corner + a·u + b·v`, `a, b ∈ [0, 1]`, facing `u × v`.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Quad {
    /// One corner.
    pub corner: [f32; 3],
    /// First edge.
    pub u: [f32; 3],
    /// Second edge.
    pub v: [f32; 3],
}

/// A sphere.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sphere {
    /// Centre.
    pub centre: [f32; 3],
    /// Radius (> 0).
    pub radius: f32,
}

/// One shape of a scene file: exactly one of `mesh`, `quad`, `sphere`; a mesh may be scaled,
/// turned about +y (degrees) and translated, in that order.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShapeSpec {
    /// A mesh file (.obj, .obj.zst, .gltf, .glb), relative to the scene file.
    #[serde(default)]
    pub mesh: Option<String>,
    /// A built-in quad.
    #[serde(default)]
    pub quad: Option<Quad>,
    /// A built-in sphere.
    #[serde(default)]
    pub sphere: Option<Sphere>,
    /// Uniform scale of a mesh.
    #[serde(default)]
    pub scale: Option<f32>,
    /// Rotation of a mesh about +y, degrees.
    #[serde(default)]
    pub rotate_y_deg: Option<f32>,
    /// Translation of a mesh.
    #[serde(default)]
    pub translate: Option<[f32; 3]>,
}

fn finite(v: &[f32], what: &str) -> Result<()> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(GiloError::NonFinite(format!("{what} {v:?} is not finite")))
    }
}

/// The two triangles of a quad, with its flat normal at every corner.
pub fn quad_mesh(q: &Quad) -> Result<Mesh> {
    finite(&[q.corner, q.u, q.v].concat(), "quad")?;
    let (c, u, v) = (Vec3::from(q.corner), Vec3::from(q.u), Vec3::from(q.v));
    let n = u.cross(v);
    if !(n.length() > 0.0 && n.length().is_finite()) {
        return Err(GiloError::InvalidArgument(format!("quad edges {:?} and {:?} are parallel", q.u, q.v)));
    }
    let n = n.normalize().to_array();
    Ok(Mesh {
        positions: [c, c + u, c + u + v, c + v].map(|p| p.to_array()).to_vec(),
        normals: vec![n; 4],
        uvs: None,
        albedo: None,
        triangles: vec![[0, 1, 2], [0, 2, 3]],
    })
}

/// A latitude–longitude sphere of [`SPHERE_SEGMENTS`] segments, outward normals.
pub fn sphere_mesh(s: &Sphere) -> Result<Mesh> {
    finite(&[s.centre[0], s.centre[1], s.centre[2], s.radius], "sphere")?;
    if s.radius <= 0.0 {
        return Err(GiloError::InvalidArgument(format!("sphere radius {} must be > 0", s.radius)));
    }
    let (seg, rings) = (SPHERE_SEGMENTS, SPHERE_SEGMENTS / 2);
    let centre = Vec3::from(s.centre);
    let (mut positions, mut normals) = (Vec::new(), Vec::new());
    for r in 0..=rings {
        let theta = std::f32::consts::PI * r as f32 / rings as f32;
        for k in 0..=seg {
            let phi = std::f32::consts::TAU * k as f32 / seg as f32;
            let n = Vec3::new(theta.sin() * phi.cos(), theta.cos(), theta.sin() * phi.sin());
            positions.push((centre + s.radius * n).to_array());
            normals.push(n.to_array());
        }
    }
    let at = |r: u32, k: u32| r * (seg + 1) + k;
    let mut triangles = Vec::new();
    for r in 0..rings {
        for k in 0..seg {
            let (a, b, c, d) = (at(r, k), at(r + 1, k), at(r + 1, k + 1), at(r, k + 1));
            if r > 0 {
                triangles.push([a, d, c]);
            }
            if r + 1 < rings {
                triangles.push([a, c, b]);
            }
        }
    }
    Ok(Mesh { positions, normals, uvs: None, albedo: None, triangles })
}

impl ShapeSpec {
    /// The shape's triangles; a mesh path is resolved against `base`.
    pub fn mesh(&self, base: &Path) -> Result<Mesh> {
        let given = [self.mesh.is_some(), self.quad.is_some(), self.sphere.is_some()].iter().filter(|b| **b).count();
        if given != 1 {
            return Err(GiloError::Format("a shape needs exactly one of mesh, quad, sphere".into()));
        }
        if let Some(q) = &self.quad {
            return quad_mesh(q);
        }
        if let Some(s) = &self.sphere {
            return sphere_mesh(s);
        }
        let path = base.join(self.mesh.as_ref().expect("counted above"));
        let mut mesh = Mesh::read(&path)?;
        let scale = self.scale.unwrap_or(1.0);
        let (angle, t) =
            (self.rotate_y_deg.unwrap_or(0.0).to_radians(), Vec3::from(self.translate.unwrap_or([0.0; 3])));
        finite(&[scale, angle, t.x, t.y, t.z], "mesh transform")?;
        if scale <= 0.0 {
            return Err(GiloError::InvalidArgument(format!("mesh scale {scale} must be > 0")));
        }
        let rot = glam::Mat3::from_rotation_y(angle);
        mesh.positions.iter_mut().for_each(|p| *p = (rot * (scale * Vec3::from(*p)) + t).to_array());
        mesh.normals.iter_mut().for_each(|n| *n = (rot * Vec3::from(*n)).to_array());
        Ok(mesh)
    }
}

/// Appends `other` to `into`, offsetting its indices (positions, normals and triangles only).
pub fn append(into: &mut Mesh, other: &Mesh) {
    let offset = into.positions.len() as u32;
    into.positions.extend_from_slice(&other.positions);
    into.normals.extend_from_slice(&other.normals);
    into.triangles.extend(other.triangles.iter().map(|t| t.map(|i| i + offset)));
}
