//! `gilo bench scene`: rays per second of closest-hit and occlusion queries on the obvhs BVH
//! against the brute-force loop over every triangle, per mesh, on one thread, in one run.

use clap::Args;
use gilo_core::GiloError;
use gilo_core::synthetic::Rng;
use gilo_scene::{Mesh, PreparedRay, RayScene};
use serde_json::json;
use std::hint::black_box;
use std::path::PathBuf;
use std::time::Instant;

/// Options of `gilo bench scene`.
#[derive(Args)]
pub struct BenchSceneArgs {
    /// Meshes (.obj, .obj.zst, .gltf, .glb).
    #[arg(required = true)]
    meshes: Vec<PathBuf>,
    /// Rays through the BVH per query kind.
    #[arg(long, default_value_t = 200_000)]
    rays: usize,
    /// Rays through the brute-force loop per query kind.
    #[arg(long, default_value_t = 200)]
    brute_rays: usize,
}

/// Random rays from the mesh's padded bounding box in uniform directions.
fn rays(mesh: &Mesh, n: usize, seed: u64) -> Result<Vec<PreparedRay>, GiloError> {
    let (lo, hi) = mesh.bounds();
    let mut rng = Rng::new(seed);
    (0..n)
        .map(|_| {
            let o = [0, 1, 2].map(|k| {
                let pad = 0.2 * (hi[k] - lo[k]) as f64;
                rng.uniform(lo[k] as f64 - pad, hi[k] as f64 + pad) as f32
            });
            let d = [0, 1, 2].map(|_| rng.uniform(-1.0, 1.0) as f32);
            PreparedRay::new(o, d, 0.0, f32::INFINITY)
        })
        .collect()
}

fn rays_per_second(rays: &[PreparedRay], mut query: impl FnMut(&PreparedRay) -> bool) -> f64 {
    let start = Instant::now();
    let hits = rays.iter().filter(|r| query(r)).count();
    black_box(hits);
    rays.len() as f64 / start.elapsed().as_secs_f64()
}

/// Runs the benchmark and prints one JSON object per mesh.
pub fn run(a: BenchSceneArgs) -> Result<(), GiloError> {
    for path in &a.meshes {
        let mesh = Mesh::read(path)?;
        let triangles = mesh.triangles.len();
        let start = Instant::now();
        let scene = RayScene::new(mesh)?;
        let build_s = start.elapsed().as_secs_f64();
        let fast = rays(scene.mesh(), a.rays.max(1), 1)?;
        let slow = rays(scene.mesh(), a.brute_rays.max(1), 1)?;
        let closest = rays_per_second(&fast, |r| scene.closest_hit(r).is_some());
        let occlusion = rays_per_second(&fast, |r| scene.occluded(r));
        let brute = rays_per_second(&slow, |r| scene.closest_hit_brute_force(r).is_some());
        let row = json!({
            "mesh": path.display().to_string(),
            "triangles": triangles,
            "bvh_build_s": build_s,
            "closest_hit_rays_per_s": closest,
            "occlusion_rays_per_s": occlusion,
            "brute_force_rays_per_s": brute,
            "closest_hit_speedup": closest / brute,
        });
        println!("{row}");
    }
    Ok(())
}
