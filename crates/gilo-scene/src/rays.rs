//! Ray queries on a mesh: closest hit with barycentrics and an any-hit occlusion test that stops
//! at the first hit, over an obvhs BVH2, with the watertight ray/triangle test of Woop, Benthin
//! and Wald 2013 (no ray leaks through a shared edge or vertex). The brute-force loops over every
//! triangle use the same test, so the two agree exactly.

use crate::mesh::Mesh;
use gilo_core::{GiloError, Result};
use glam::{Vec3, Vec3A};
use obvhs::BvhBuildParams;
use obvhs::aabb::Aabb;
use obvhs::bvh2::Bvh2;
use obvhs::bvh2::builder::build_bvh2;
use obvhs::ray::Ray;

/// A ray `origin + t · direction`, `t ∈ [t_min, t_max]`, prepared for the watertight test: the
/// axis `kz` of the largest direction component and the shear `(Sx, Sy, Sz)` that maps the ray
/// onto +z.
#[derive(Debug, Clone, Copy)]
pub struct PreparedRay {
    origin: Vec3,
    direction: Vec3,
    t_min: f32,
    t_max: f32,
    axes: [usize; 3],
    shear: [f32; 3],
}

impl PreparedRay {
    /// Prepares a ray; `direction` need not be normalised but must be finite and non-zero.
    pub fn new(origin: [f32; 3], direction: [f32; 3], t_min: f32, t_max: f32) -> Result<Self> {
        let (o, d) = (Vec3::from(origin), Vec3::from(direction));
        if !(o.is_finite() && d.is_finite() && d != Vec3::ZERO && t_min <= t_max && !t_min.is_nan()) {
            return Err(GiloError::InvalidArgument(format!("bad ray {origin:?} → {direction:?}")));
        }
        let kz = d.abs().max_position();
        let (mut kx, mut ky) = ((kz + 1) % 3, (kz + 2) % 3);
        if d[kz] < 0.0 {
            std::mem::swap(&mut kx, &mut ky);
        }
        let shear = [d[kx] / d[kz], d[ky] / d[kz], 1.0 / d[kz]];
        Ok(Self { origin: o, direction: d, t_min, t_max, axes: [kx, ky, kz], shear })
    }

    /// The watertight test against a triangle: `(t, [b0, b1, b2])` with `p = Σ b_k v_k`, or `None`.
    pub fn intersect(&self, v: [Vec3; 3], t_max: f32) -> Option<(f32, [f32; 3])> {
        let [kx, ky, kz] = self.axes;
        let [sx, sy, sz] = self.shear;
        let rel = v.map(|p| p - self.origin);
        let xy = rel.map(|p| (p[kx] - sx * p[kz], p[ky] - sy * p[kz]));
        let ((ax, ay), (bx, by), (cx, cy)) = (xy[0], xy[1], xy[2]);
        let mut uvw = [cx * by - cy * bx, ax * cy - ay * cx, bx * ay - by * ax];
        if uvw.contains(&0.0) {
            // On an edge in f32: decide it in f64 so that both neighbours agree.
            let (ax, ay, bx, by, cx, cy) = (ax as f64, ay as f64, bx as f64, by as f64, cx as f64, cy as f64);
            uvw = [(cx * by - cy * bx) as f32, (ax * cy - ay * cx) as f32, (bx * ay - by * ax) as f32];
        }
        let [u, w0, w1] = uvw;
        if (u < 0.0 || w0 < 0.0 || w1 < 0.0) && (u > 0.0 || w0 > 0.0 || w1 > 0.0) {
            return None;
        }
        let det = u + w0 + w1;
        if det == 0.0 {
            return None;
        }
        let t_scaled = u * sz * rel[0][kz] + w0 * sz * rel[1][kz] + w1 * sz * rel[2][kz];
        let t = t_scaled / det;
        (t >= self.t_min && t <= t_max.min(self.t_max)).then(|| (t, [u / det, w0 / det, w1 / det]))
    }

    fn obvhs_ray(&self) -> Ray {
        Ray::new(Vec3A::from(self.origin), Vec3A::from(self.direction), self.t_min, self.t_max)
    }
}

/// A closest hit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Triangle index in the mesh.
    pub triangle: u32,
    /// Ray parameter of the hit.
    pub t: f32,
    /// Barycentric weights of the triangle's three vertices.
    pub barycentric: [f32; 3],
}

/// A mesh with its BVH, ready for ray queries.
pub struct RayScene {
    mesh: Mesh,
    bvh: Bvh2,
    /// Triangle corners in BVH primitive order.
    corners: Vec<[Vec3; 3]>,
}

impl RayScene {
    /// Builds the BVH (obvhs PLOC, medium quality) over a validated mesh.
    pub fn new(mesh: Mesh) -> Result<Self> {
        mesh.validate()?;
        let aabbs: Vec<Aabb> = (0..mesh.triangles.len())
            .map(|t| {
                let [a, b, c] = mesh.triangle(t).map(Vec3A::from);
                let (lo, hi) = (a.min(b).min(c), a.max(b).max(c));
                // Padded by a few ulps, so that a ray running exactly along a box face (an
                // axis-parallel ray through a mesh corner) is not lost to the slab test's 0·∞.
                let pad = Vec3A::splat(f32::EPSILON * 4.0) * lo.abs().max(hi.abs()).max(Vec3A::ONE);
                Aabb::new(lo - pad, hi + pad)
            })
            .collect();
        let mut time = std::time::Duration::default();
        let bvh = build_bvh2(&aabbs, BvhBuildParams::medium_build(), &mut time);
        let corners = bvh.primitive_indices.iter().map(|&t| mesh.triangle(t as usize)).collect();
        Ok(Self { mesh, bvh, corners })
    }

    /// The mesh.
    pub fn mesh(&self) -> &Mesh {
        &self.mesh
    }

    /// The closest hit along `ray`. Where two triangles are hit at exactly the same t
    /// (coplanar duplicates, as interiors have), either may be returned.
    pub fn closest_hit(&self, ray: &PreparedRay) -> Option<Hit> {
        let mut best: Option<Hit> = None;
        let mut hit = obvhs::ray::RayHit::none();
        self.bvh.ray_traverse(ray.obvhs_ray(), &mut hit, |r, prim| {
            let Some((t, b)) = ray.intersect(self.corners[prim], r.tmax) else {
                return f32::INFINITY;
            };
            if best.is_none_or(|h| t < h.t) {
                best = Some(Hit { triangle: self.bvh.primitive_indices[prim], t, barycentric: b });
            }
            t
        });
        best
    }

    /// True when anything blocks `ray` (the traversal stops at the first hit).
    pub fn occluded(&self, ray: &PreparedRay) -> bool {
        !self.bvh.ray_traverse_miss(ray.obvhs_ray(), |r, prim| {
            ray.intersect(self.corners[prim], r.tmax).map_or(f32::INFINITY, |(t, _)| t)
        })
    }

    /// [`RayScene::closest_hit`] by testing every triangle (the reference).
    pub fn closest_hit_brute_force(&self, ray: &PreparedRay) -> Option<Hit> {
        let mut best: Option<Hit> = None;
        for t in 0..self.mesh.triangles.len() {
            if let Some((d, b)) = ray.intersect(self.mesh.triangle(t), best.map_or(f32::INFINITY, |h| h.t))
                && best.is_none_or(|h| d < h.t)
            {
                best = Some(Hit { triangle: t as u32, t: d, barycentric: b });
            }
        }
        best
    }

    /// The interpolated unit normal at a hit.
    pub fn shading_normal(&self, hit: &Hit) -> [f32; 3] {
        let tri = self.mesh.triangles[hit.triangle as usize];
        let n =
            (0..3).fold(Vec3::ZERO, |acc, k| acc + hit.barycentric[k] * Vec3::from(self.mesh.normals[tri[k] as usize]));
        n.normalize_or(Vec3::Y).to_array()
    }
}
