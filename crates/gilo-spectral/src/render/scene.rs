//! The scene file (JSON) and the scene it builds: one BVH over every shape, a material or a
//! light per triangle, area lights, an optional uniform environment and a pinhole camera.
//!
//! ```json
//! {
//!   "camera": {"eye": [0, 1, 3], "target": [0, 0.5, 0], "fov_y_deg": 40, "width": 64, "height": 64},
//!   "max_depth": 1, "spp": 16,
//!   "materials": {
//!     "bunny": {"operator": "herpiora.json", "measured": "HERPIORA.BFC"},
//!     "grey": {"reflectance": {"rgb": [0.5, 0.5, 0.5]}}
//!   },
//!   "objects": [{"shape": {"mesh": "bunny.obj", "scale": 5}, "material": "bunny"}],
//!   "lights": [{"shape": {"quad": {"corner": [-1, 2, -1], "u": [2, 0, 0], "v": [0, 0, 2]}},
//!               "emission": {"gaussians": [[1, 450, 10]], "scale": 20}}],
//!   "environment": {"illuminant": "D65", "scale": 0.1}
//! }
//! ```
//!
//! A material is a `reflectance` spectrum ([`super::spectrum`]) or a fitted fluorescent
//! `operator` (a hybrid operator file from `gilo spectral fit-material`), optionally with the
//! `measured` matrix it was fitted to (for the fitted-operator bias). Quads emit on the side
//! `u × v` faces; lights are black. Paths are relative to the scene file; every error names it.

use super::material::{Emission, Material, Observer};
use super::shapes::{ShapeSpec, append};
use super::spectrum::SpectrumSpec;
use crate::bispectral::Bispectral;
use crate::dense::DenseOperator;
use crate::measured::MeasuredOperator;
use gilo_core::hybrid::HybridOperator;
use gilo_core::io::read_hybrid;
use gilo_core::{GiloError, Result};
use gilo_scene::camera::Camera;
use gilo_scene::mesh::Mesh;
use gilo_scene::rays::RayScene;
use glam::DVec3;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::Path;

/// The camera entry.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    /// Eye position.
    pub eye: [f32; 3],
    /// Look-at point.
    pub target: [f32; 3],
    /// Vertical field of view, degrees.
    #[serde(default)]
    pub fov_y_deg: Option<f32>,
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
}

/// A material entry: exactly one of `reflectance` and `operator`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaterialSpec {
    /// A plain diffuse reflectance.
    #[serde(default)]
    pub reflectance: Option<SpectrumSpec>,
    /// A fitted hybrid operator file.
    #[serde(default)]
    pub operator: Option<String>,
    /// The measured matrix (BFC-450 or CSV) the operator was fitted to.
    #[serde(default)]
    pub measured: Option<String>,
}

/// An object entry.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectSpec {
    /// Its shape.
    pub shape: ShapeSpec,
    /// A key of `materials`.
    pub material: String,
}

/// A light entry.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LightSpec {
    /// Its shape.
    pub shape: ShapeSpec,
    /// Its emitted radiance spectrum.
    pub emission: SpectrumSpec,
}

/// The whole file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    /// The camera and image size.
    pub camera: CameraSpec,
    /// Surface vertices per path (1: direct light only).
    #[serde(default)]
    pub max_depth: Option<usize>,
    /// Samples per pixel of `gilo spectral render`.
    #[serde(default)]
    pub spp: Option<u32>,
    /// Materials by name.
    pub materials: BTreeMap<String, MaterialSpec>,
    /// Objects.
    pub objects: Vec<ObjectSpec>,
    /// Area lights.
    #[serde(default)]
    pub lights: Vec<LightSpec>,
    /// A uniform environment's radiance spectrum.
    #[serde(default)]
    pub environment: Option<SpectrumSpec>,
}

/// What a triangle is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Surface {
    /// A diffuse surface of material `i`.
    Material(u32),
    /// Part of area light `i`.
    Light(u32),
}

/// An area light: its triangles with their cumulative areas, and its emission.
#[derive(Debug, Clone)]
pub struct AreaLight {
    /// Triangle indices in the scene mesh.
    pub triangles: Vec<u32>,
    /// Cumulative triangle areas (the last is the total).
    pub cumulative: Vec<f64>,
    /// Emitted radiance.
    pub emission: Emission,
}

impl AreaLight {
    /// The total area.
    pub fn area(&self) -> f64 {
        *self.cumulative.last().expect("a light has triangles")
    }
}

/// A scene ready to render.
pub struct Scene {
    /// The BVH over every triangle.
    pub rays: RayScene,
    /// What each triangle is.
    pub surfaces: Vec<Surface>,
    /// Unit geometric normal of each triangle (its winding's side).
    pub normals: Vec<DVec3>,
    /// Materials.
    pub materials: Vec<Material>,
    /// The measured operator of each material that names one, on the reference grid.
    pub measured: Vec<Option<DenseOperator>>,
    /// Area lights.
    pub lights: Vec<AreaLight>,
    /// The uniform environment.
    pub environment: Option<Emission>,
    /// The camera.
    pub camera: Camera,
    /// Image width and height.
    pub size: (u32, u32),
    /// Default maximum depth.
    pub max_depth: usize,
    /// Default samples per pixel.
    pub spp: u32,
    /// The colour-matching functions.
    pub observer: Observer,
    /// A length for ray offsets: 1e-4 of the bounding box diagonal.
    pub epsilon: f64,
}

/// Default maximum depth when the file gives none.
pub const DEFAULT_MAX_DEPTH: usize = 4;
/// Default samples per pixel when the file gives none.
pub const DEFAULT_SPP: u32 = 16;

impl Scene {
    /// Reads and builds a scene file; every error names `path`.
    pub fn read(path: &Path) -> Result<Scene> {
        let bytes = std::fs::read(path).map_err(|e| GiloError::Io(e).in_file(path))?;
        let file: SceneFile = serde_json::from_slice(&bytes)
            .map_err(|e| GiloError::Format(format!("invalid scene: {e}")).in_file(path))?;
        let base = path.parent().unwrap_or(Path::new("."));
        // An error about a file the scene names (a mesh, an operator) names the scene file too.
        Self::build(&file, base).map_err(|e| GiloError::InFile { path: path.into(), source: Box::new(e) })
    }

    /// Builds a parsed scene file; relative paths resolve against `base`.
    pub fn build(file: &SceneFile, base: &Path) -> Result<Scene> {
        let observer = Observer::new()?;
        let grid = observer.grid.clone();
        let (mut materials, mut measured, mut index) = (Vec::new(), Vec::new(), BTreeMap::new());
        for (name, spec) in &file.materials {
            let (operator, dense) = material_operator(spec, base).map_err(|e| named("material", name, e))?;
            let i = materials.len() as u32;
            index.insert(name.clone(), i);
            materials.push(Material::new(name, i, operator, &grid).map_err(|e| named("material", name, e))?);
            measured.push(dense);
        }
        let mut mesh = Mesh::default();
        let mut surfaces = Vec::new();
        for (k, o) in file.objects.iter().enumerate() {
            let &m = index.get(&o.material).ok_or_else(|| {
                GiloError::InvalidArgument(format!(
                    "object {k} names the unknown material \"{}\" (known: {})",
                    o.material,
                    file.materials.keys().cloned().collect::<Vec<_>>().join(", ")
                ))
            })?;
            let part = o.shape.mesh(base).map_err(|e| named("object", &k.to_string(), e))?;
            surfaces.extend(std::iter::repeat_n(Surface::Material(m), part.triangles.len()));
            append(&mut mesh, &part);
        }
        let mut light_parts = Vec::new();
        for (k, l) in file.lights.iter().enumerate() {
            let emission = l.emission.resolve(base, false).map_err(|e| named("light", &k.to_string(), e))?;
            let part = l.shape.mesh(base).map_err(|e| named("light", &k.to_string(), e))?;
            let first = mesh.triangles.len() as u32;
            surfaces.extend(std::iter::repeat_n(Surface::Light(k as u32), part.triangles.len()));
            light_parts.push((first..first + part.triangles.len() as u32, Emission::new(emission, &grid)?));
            append(&mut mesh, &part);
        }
        if mesh.triangles.is_empty() {
            return Err(GiloError::InvalidArgument("the scene has no objects".into()));
        }
        let environment = match &file.environment {
            Some(e) => Some(Emission::new(e.resolve(base, false).map_err(|e| named("environment", "", e))?, &grid)?),
            None => None,
        };
        if light_parts.is_empty() && environment.is_none() {
            return Err(GiloError::InvalidArgument("the scene has no light (no lights, no environment)".into()));
        }
        let normals: Vec<DVec3> = (0..mesh.triangles.len())
            .map(|t| {
                let [a, b, c] = mesh.triangle(t).map(|p| p.as_dvec3());
                (b - a).cross(c - a).normalize_or_zero()
            })
            .collect();
        let area = |t: u32| {
            let [a, b, c] = mesh.triangle(t as usize).map(|p| p.as_dvec3());
            0.5 * (b - a).cross(c - a).length()
        };
        let lights = light_parts
            .into_iter()
            .map(|(tris, emission)| {
                let triangles: Vec<u32> = tris.collect();
                let cumulative = triangles
                    .iter()
                    .scan(0.0, |s, &t| {
                        *s += area(t);
                        Some(*s)
                    })
                    .collect();
                AreaLight { triangles, cumulative, emission }
            })
            .collect::<Vec<_>>();
        if let Some(k) = lights.iter().position(|l| !(l.area() > 0.0 && l.area().is_finite())) {
            return Err(GiloError::InvalidArgument(format!("light {k} has no area")));
        }
        let (lo, hi) = mesh.bounds();
        let epsilon = 1e-4 * (glam::Vec3::from(hi) - glam::Vec3::from(lo)).length() as f64;
        let c = &file.camera;
        if c.width == 0 || c.height == 0 {
            return Err(GiloError::InvalidArgument("the camera's width and height must be ≥ 1".into()));
        }
        let camera = Camera::look_at(c.eye, c.target, c.fov_y_deg.unwrap_or(gilo_scene::camera::DEFAULT_FOV_Y_DEG))?;
        let max_depth = file.max_depth.unwrap_or(DEFAULT_MAX_DEPTH);
        if max_depth == 0 {
            return Err(GiloError::InvalidArgument("max_depth must be at least 1".into()));
        }
        Ok(Scene {
            rays: RayScene::new(mesh)?,
            surfaces,
            normals,
            materials,
            measured,
            lights,
            environment,
            camera,
            size: (c.width, c.height),
            max_depth,
            spp: file.spp.unwrap_or(DEFAULT_SPP).max(1),
            observer,
            epsilon,
        })
    }

    /// The number of lights next-event estimation chooses from (area lights and environment).
    pub fn light_count(&self) -> usize {
        self.lights.len() + usize::from(self.environment.is_some())
    }
}

/// Names the entry an error came from.
fn named(kind: &str, name: &str, e: GiloError) -> GiloError {
    match e {
        GiloError::InFile { .. } => e,
        other => GiloError::InvalidArgument(format!("{kind} {name}: {other}")),
    }
}

/// A material's operator, and its measured matrix on the reference grid when it names one.
fn material_operator(spec: &MaterialSpec, base: &Path) -> Result<(HybridOperator, Option<DenseOperator>)> {
    match (&spec.reflectance, &spec.operator) {
        (Some(r), None) => {
            if spec.measured.is_some() {
                return Err(GiloError::Format("measured goes with an operator, not a reflectance".into()));
            }
            Ok((HybridOperator::identity_like(r.resolve(base, true)?)?, None))
        }
        (None, Some(file)) => {
            let path = base.join(file);
            let op = read_hybrid(&path)?;
            if op.channels() != 1 {
                return Err(GiloError::Channels(op.channels(), 1).in_file(&path));
            }
            let dense = match &spec.measured {
                Some(m) => {
                    let path = base.join(m);
                    let measured = MeasuredOperator::new(&Bispectral::read(&path)?);
                    let grid = super::material::reference_grid();
                    Some(DenseOperator::from_parts(grid, |l| measured.reflectance(l), |o, i| measured.density(o, i)))
                }
                None => None,
            };
            Ok((op, dense))
        }
        _ => Err(GiloError::Format("a material needs exactly one of reflectance, operator".into())),
    }
}
