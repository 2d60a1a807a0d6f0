//! The scene a transport is computed over: the mesh as loaded, an optional receiving ground
//! plane, a diffuse albedo per vertex, the BVH, and the groups of vertices that share one value.
//!
//! * **Vertices.** The mesh's vertices in file order, then (with a ground) the ground's
//!   `(G+1)²` grid vertices row by row. Every per-vertex output follows this order.
//! * **Ground.** A square in the plane `y = y_min − gap` (`gap = 10⁻³` of the mesh's bounding
//!   diagonal, so the mesh touches it for contact shadows without coplanar faces), centred under
//!   the mesh, of side twice the larger horizontal extent, normal +y, split into G×G quads.
//! * **Albedo.** `--albedo` when given (for the ground too), else the file's vertex colours or
//!   materials, else [`DEFAULT_ALBEDO`]; every component must lie in `[0, 1]`.
//! * **Shared values.** Vertices with the same position, normal and albedo (the copies of a
//!   chart seam, which split a vertex only for its UVs) form one group; its first vertex in file
//!   order is computed and the others copy it, so both sides of a seam agree exactly.
//! * **Rays** start at the vertex pushed off the surface by `ε = 10⁻⁴` of the mesh's diagonal
//!   along its normal.
//! * **Hash.** [`PrtScene::hash`] is FNV-1a over the positions, normals, albedos and triangles:
//!   a transport file records it and every reader checks it against its mesh.

use gilo_core::{GiloError, Result};
use gilo_scene::mesh::DEFAULT_ALBEDO;
use gilo_scene::{Mesh, PreparedRay, RayScene};
use glam::Vec3;
use std::collections::HashMap;
use std::path::Path;

/// Default ground resolution: quads per side.
pub const DEFAULT_GROUND_RES: u32 = 64;

/// How a scene is built from a mesh.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneOptions {
    /// Add the receiving ground plane with this many quads per side (`None`: no ground).
    pub ground: Option<u32>,
    /// Albedo for every vertex (mesh and ground), overriding the file's.
    pub albedo: Option<[f32; 3]>,
    /// Accept edges shared by more than two triangles (interiors modelled as triangle soups),
    /// with a warning, instead of rejecting the mesh.
    pub allow_non_manifold: bool,
}

/// A mesh with a ground, albedos, a BVH and seam groups, ready for transport.
pub struct PrtScene {
    rays: RayScene,
    albedo: Vec<[f32; 3]>,
    /// For each vertex, the vertex whose value it copies (itself for a group's first).
    canonical: Vec<u32>,
    /// Vertices of the mesh as loaded (the ground's follow them).
    mesh_vertices: usize,
    /// Offset of ray origins along the normal.
    epsilon: f32,
    hash: u64,
}

impl PrtScene {
    /// Reads a mesh file and builds the scene; errors name the file.
    pub fn read(path: &Path, options: SceneOptions) -> Result<Self> {
        let mesh = Mesh::read(path)?;
        Self::new(mesh, options).map_err(|e| e.in_file(path))
    }

    /// Builds the scene: checks the mesh (a triangle of area, manifold edges, albedo in
    /// `[0, 1]`), adds the ground and the albedo, builds the BVH.
    pub fn new(mesh: Mesh, options: SceneOptions) -> Result<Self> {
        mesh.validate()?;
        check_geometry(&mesh, options.allow_non_manifold)?;
        if let Some(a) = options.albedo {
            check_albedo(&a, "--albedo")?;
        }
        let n = mesh.positions.len();
        let mut albedo = match (options.albedo, &mesh.albedo) {
            (Some(a), _) => vec![a; n],
            (None, Some(per_vertex)) => per_vertex.clone(),
            (None, None) => vec![DEFAULT_ALBEDO; n],
        };
        if let Some((v, a)) = albedo.iter().enumerate().find(|(_, a)| check_albedo(a, "").is_err()) {
            return Err(GiloError::Format(format!("vertex {v} has albedo {a:?} outside [0, 1]")));
        }
        let (lo, hi) = mesh.bounds();
        let diagonal = (Vec3::from(hi) - Vec3::from(lo)).length();
        let mut full = mesh;
        full.uvs = None;
        if let Some(g) = options.ground {
            let ground = ground_plane(lo, hi, diagonal, g)?;
            albedo.extend(std::iter::repeat_n(options.albedo.unwrap_or(DEFAULT_ALBEDO), ground.positions.len()));
            let offset = full.positions.len() as u32;
            full.positions.extend(ground.positions);
            full.normals.extend(ground.normals);
            full.triangles.extend(ground.triangles.iter().map(|t| t.map(|i| i + offset)));
        }
        full.albedo = Some(albedo.clone());
        let canonical = seam_groups(&full, &albedo);
        let hash = scene_hash(&full, &albedo);
        let rays = RayScene::new(full)?;
        Ok(Self { rays, albedo, canonical, mesh_vertices: n, epsilon: 1e-4 * diagonal.max(f32::MIN_POSITIVE), hash })
    }

    /// The built-in `plane-occluders` scene (like the paper's Fig. 17): a unit plane in y = 0
    /// (G×G quads) under three small boxes floating at different heights, so a sun casts sharp
    /// shadows of different widths.
    pub fn plane_occluders(ground_res: u32, albedo: Option<[f32; 3]>) -> Result<Self> {
        let mut mesh = ground_grid([-1.0, 0.0, -1.0], 2.0, ground_res)?;
        for (centre, half) in [([-0.4, 0.25, -0.3], 0.08), ([0.35, 0.12, 0.1], 0.12), ([-0.05, 0.45, 0.45], 0.05)] {
            let boxed = box_mesh(Vec3::from(centre), half);
            let offset = mesh.positions.len() as u32;
            mesh.positions.extend(boxed.positions);
            mesh.normals.extend(boxed.normals);
            mesh.triangles.extend(boxed.triangles.iter().map(|t| t.map(|i| i + offset)));
        }
        Self::new(mesh, SceneOptions { ground: None, albedo, allow_non_manifold: false })
    }

    /// The scene's mesh (mesh vertices, then the ground's).
    pub fn mesh(&self) -> &Mesh {
        self.rays.mesh()
    }

    /// The ray queries.
    pub fn rays(&self) -> &RayScene {
        &self.rays
    }

    /// The number of vertices (mesh and ground).
    pub fn vertices(&self) -> usize {
        self.albedo.len()
    }

    /// The number of vertices of the mesh as loaded.
    pub fn mesh_vertices(&self) -> usize {
        self.mesh_vertices
    }

    /// The albedo of each vertex.
    pub fn albedo(&self) -> &[[f32; 3]] {
        &self.albedo
    }

    /// True when every albedo is grey (r = g = b): transports then have one channel.
    pub fn is_grey(&self) -> bool {
        self.albedo.iter().all(|a| a[0] == a[1] && a[1] == a[2])
    }

    /// The transport channels C: 1 for grey albedos, else 3.
    pub fn channels(&self) -> usize {
        if self.is_grey() { 1 } else { 3 }
    }

    /// The vertex whose value vertex `v` copies.
    pub fn canonical(&self, v: usize) -> usize {
        self.canonical[v] as usize
    }

    /// The vertices whose value is their own (the first of each seam group), in order.
    pub fn own_vertices(&self) -> Vec<usize> {
        (0..self.vertices()).filter(|&v| self.canonical(v) == v).collect()
    }

    /// The FNV-1a hash of the scene's geometry and albedo.
    pub fn hash(&self) -> u64 {
        self.hash
    }

    /// The hash as the 16 hex digits files record.
    pub fn hash_hex(&self) -> String {
        format!("{:016x}", self.hash)
    }

    /// Checks a hash recorded in a file against this scene.
    pub fn check_hash(&self, recorded: &str) -> Result<()> {
        if recorded != self.hash_hex() {
            return Err(GiloError::Format(format!(
                "computed for a scene with hash {recorded}, but this mesh (with these --ground/--albedo options) has hash {}",
                self.hash_hex()
            )));
        }
        Ok(())
    }

    /// The ray origin of vertex `v` (pushed off along its normal) and its unit normal.
    pub fn origin(&self, v: usize) -> ([f32; 3], [f64; 3]) {
        let mesh = self.mesh();
        let n = Vec3::from(mesh.normals[v]).normalize_or(Vec3::Y);
        ((Vec3::from(mesh.positions[v]) + self.epsilon * n).to_array(), n.as_dvec3().to_array())
    }

    /// True when the ray from `origin` towards `d` escapes the scene.
    pub fn escapes(&self, origin: [f32; 3], d: [f64; 3]) -> bool {
        PreparedRay::new(origin, d.map(|x| x as f32), 0.0, f32::INFINITY).is_ok_and(|r| !self.rays.occluded(&r))
    }

    /// The closest hit from `origin` towards `d`: its three vertices and their weights.
    pub fn hit(&self, origin: [f32; 3], d: [f64; 3]) -> Option<([u32; 3], [f32; 3])> {
        let ray = PreparedRay::new(origin, d.map(|x| x as f32), 0.0, f32::INFINITY).ok()?;
        let hit = self.rays.closest_hit(&ray)?;
        Some((self.mesh().triangles[hit.triangle as usize], hit.barycentric))
    }
}

/// Checks an albedo: finite, each component in `[0, 1]`.
fn check_albedo(a: &[f32; 3], what: &str) -> Result<()> {
    if a.iter().all(|x| (0.0..=1.0).contains(x)) {
        Ok(())
    } else {
        Err(GiloError::InvalidArgument(format!("{what} albedo {a:?} must have components in [0, 1]")))
    }
}

/// Parses `--albedo A` or `--albedo R,G,B`.
pub fn parse_albedo(text: &str) -> Result<[f32; 3]> {
    let bad = || GiloError::InvalidArgument(format!("--albedo \"{text}\" must be A or R,G,B with values in [0, 1]"));
    let v: Vec<f32> = text.split(',').map(|s| s.trim().parse::<f32>().map_err(|_| bad())).collect::<Result<_>>()?;
    let a = match v[..] {
        [g] => [g; 3],
        [r, g, b] => [r, g, b],
        _ => return Err(bad()),
    };
    check_albedo(&a, "--albedo").map_err(|_| bad())?;
    Ok(a)
}

/// Rejects meshes whose triangles all have zero area, and (unless `allow_non_manifold`, which
/// logs their count) non-manifold ones: an edge (between welded positions) shared by more than
/// two triangles of non-zero area.
fn check_geometry(mesh: &Mesh, allow_non_manifold: bool) -> Result<()> {
    let key = |v: u32| mesh.positions[v as usize].map(f32::to_bits);
    let mut edges: HashMap<([u32; 3], [u32; 3]), u32> = HashMap::new();
    let (mut with_area, mut non_manifold) = (0usize, 0usize);
    for (t, tri) in mesh.triangles.iter().enumerate() {
        let [a, b, c] = mesh.triangle(t);
        if (b - a).cross(c - a).length_squared() <= 0.0 {
            continue;
        }
        with_area += 1;
        for k in 0..3 {
            let (p, q) = (key(tri[k]), key(tri[(k + 1) % 3]));
            let count = edges.entry(if p < q { (p, q) } else { (q, p) }).or_default();
            *count += 1;
            if *count == 3 {
                non_manifold += 1;
                if !allow_non_manifold {
                    return Err(GiloError::Format(format!(
                        "the mesh is not manifold: the edge {:?}–{:?} of triangle {t} borders more than two \
                         triangles (--allow-non-manifold accepts it)",
                        mesh.positions[tri[k] as usize],
                        mesh.positions[tri[(k + 1) % 3] as usize]
                    )));
                }
            }
        }
    }
    if non_manifold > 0 {
        tracing::warn!("{non_manifold} edges border more than two triangles (accepted: --allow-non-manifold)");
    }
    if with_area == 0 {
        return Err(GiloError::Format("the mesh is degenerate: every triangle has zero area".into()));
    }
    Ok(())
}

/// For each vertex, the first vertex with the same position, normal and albedo bits.
fn seam_groups(mesh: &Mesh, albedo: &[[f32; 3]]) -> Vec<u32> {
    let mut first: HashMap<[u32; 9], u32> = HashMap::new();
    (0..mesh.positions.len())
        .map(|v| {
            let (p, n, a) = (mesh.positions[v], mesh.normals[v], albedo[v]);
            let key = [p[0], p[1], p[2], n[0], n[1], n[2], a[0], a[1], a[2]].map(f32::to_bits);
            *first.entry(key).or_insert(v as u32)
        })
        .collect()
}

/// FNV-1a (64-bit) over the positions, normals, albedos and triangles, little-endian.
fn scene_hash(mesh: &Mesh, albedo: &[[f32; 3]]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bytes: &[u8]| {
        for &b in bytes {
            h = (h ^ b as u64).wrapping_mul(0x0100_0000_01b3);
        }
    };
    for v in mesh.positions.iter().chain(&mesh.normals).chain(albedo) {
        v.iter().for_each(|x| eat(&x.to_le_bytes()));
    }
    for t in &mesh.triangles {
        t.iter().for_each(|i| eat(&i.to_le_bytes()));
    }
    h
}

/// The ground under a mesh with bounds `lo`, `hi` (see the module docs).
fn ground_plane(lo: [f32; 3], hi: [f32; 3], diagonal: f32, segments: u32) -> Result<Mesh> {
    let side = 2.0 * (hi[0] - lo[0]).max(hi[2] - lo[2]).max(f32::MIN_POSITIVE);
    let centre = [(lo[0] + hi[0]) / 2.0, lo[1] - 1e-3 * diagonal, (lo[2] + hi[2]) / 2.0];
    ground_grid([centre[0] - side / 2.0, centre[1], centre[2] - side / 2.0], side, segments)
}

/// A square of side `side` in the plane y = `corner[1]` from `corner`, normal +y, `segments`²
/// quads (two triangles each, counter-clockwise seen from +y).
fn ground_grid(corner: [f32; 3], side: f32, segments: u32) -> Result<Mesh> {
    if !(1..=4096).contains(&segments) {
        return Err(GiloError::InvalidArgument(format!("ground resolution {segments} must be in 1..=4096")));
    }
    let g = segments;
    let mut mesh = Mesh::default();
    for j in 0..=g {
        for i in 0..=g {
            let (x, z) = (i as f32 / g as f32, j as f32 / g as f32);
            mesh.positions.push([corner[0] + side * x, corner[1], corner[2] + side * z]);
            mesh.normals.push([0.0, 1.0, 0.0]);
        }
    }
    let at = |i: u32, j: u32| j * (g + 1) + i;
    for j in 0..g {
        for i in 0..g {
            let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
            mesh.triangles.push([a, c, b]);
            mesh.triangles.push([a, d, c]);
        }
    }
    Ok(mesh)
}

/// An axis-aligned cube of half-size `half` around `centre`: 24 vertices (four per face, with
/// the face's outward normal), 12 triangles facing out.
pub fn box_mesh(centre: Vec3, half: f32) -> Mesh {
    let mut mesh = Mesh::default();
    for axis in 0..3 {
        for sign in [-1.0f32, 1.0] {
            let mut n = Vec3::ZERO;
            n[axis] = sign;
            let (mut u, mut v) = (Vec3::ZERO, Vec3::ZERO);
            u[(axis + 1) % 3] = 1.0;
            v[(axis + 2) % 3] = 1.0;
            if sign < 0.0 {
                std::mem::swap(&mut u, &mut v);
            }
            let base = mesh.positions.len() as u32;
            for (a, b) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                mesh.positions.push((centre + half * (n + a * u + b * v)).to_array());
                mesh.normals.push(n.to_array());
            }
            mesh.triangles.push([base, base + 1, base + 2]);
            mesh.triangles.push([base, base + 2, base + 3]);
        }
    }
    mesh
}
