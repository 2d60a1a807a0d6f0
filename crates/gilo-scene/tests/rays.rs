//! The BVH against brute force on real meshes: random rays (10⁴ per mesh here, CI's budget)
//! give identical closest triangles (up to exact ties between coplanar triangles) and t, and occlusion exactly when brute force finds a hit.

mod common;

use gilo_core::synthetic::Rng;
use gilo_scene::{Mesh, PreparedRay, RayScene};
use rayon::prelude::*;

fn random_rays(mesh: &Mesh, n: usize, seed: u64) -> Vec<PreparedRay> {
    let (lo, hi) = mesh.bounds();
    let mut rng = Rng::new(seed);
    (0..n)
        .map(|_| {
            let o = [0, 1, 2].map(|k| {
                let pad = 0.2 * (hi[k] - lo[k]);
                rng.uniform((lo[k] - pad) as f64, (hi[k] + pad) as f64) as f32
            });
            let d = [0, 1, 2].map(|_| rng.uniform(-1.0, 1.0) as f32);
            let t_max = if rng.uniform(0.0, 1.0) < 0.5 { f32::INFINITY } else { rng.uniform(0.0, 2.0) as f32 };
            PreparedRay::new(o, d, 0.0, t_max).unwrap()
        })
        .collect()
}

fn agree_with_brute_force(mesh: Mesh, rays: usize) {
    let scene = RayScene::new(mesh).unwrap();
    let rays = random_rays(scene.mesh(), rays, 17);
    let (mut hits, mut occluded, mut ties) = (0, 0, 0);
    let results: Vec<_> = rays
        .par_iter()
        .map(|r| {
            let (bvh, brute) = (scene.closest_hit(r), scene.closest_hit_brute_force(r));
            (bvh, brute, scene.occluded(r), brute.is_some())
        })
        .collect();
    for (i, (bvh, brute, occ, occ_brute)) in results.into_iter().enumerate() {
        match (bvh, brute) {
            (Some(a), Some(b)) => {
                assert!((a.t - b.t).abs() <= 1e-6 * b.t.abs(), "ray {i}: t {} vs {}", a.t, b.t);
                if a.triangle != b.triangle {
                    // Coplanar duplicates: two triangles hit at the same t.
                    assert_eq!(a.t, b.t, "ray {i}: {a:?} vs {b:?}");
                    ties += 1;
                }
                let sum: f32 = a.barycentric.iter().sum();
                assert!((sum - 1.0).abs() < 1e-5 && a.barycentric.iter().all(|&w| w >= -1e-6));
                hits += 1;
            }
            (None, None) => {}
            other => panic!("ray {i}: BVH and brute force disagree: {other:?}"),
        }
        assert_eq!(occ, occ_brute, "ray {i}: occlusion");
        assert_eq!(occ, bvh.is_some(), "ray {i}: occluded exactly when something is hit");
        occluded += occ as usize;
    }
    eprintln!("{hits} hits ({ties} exact ties between coplanar triangles), {occluded} occluded of {} rays", rays.len());
    assert!(ties * 100 <= hits, "ties should be rare: {ties} of {hits}");
    assert!(hits > rays.len() / 20, "too few rays hit the mesh to test anything: {hits}");
}

/// Rays per mesh: `GILO_BVH_RAYS` (the acceptance run uses 100000), else 10⁴, which keeps the
/// brute-force side of the comparison within CI's budget.
fn ray_count() -> usize {
    let n = std::env::var("GILO_BVH_RAYS").ok().and_then(|v| v.parse().ok()).unwrap_or(10_000);
    eprintln!("comparing {n} rays per mesh (GILO_BVH_RAYS)");
    n
}

#[test]
fn bunny_bvh_matches_brute_force() {
    if let Some(p) = common::shared_mesh("bunny.obj") {
        agree_with_brute_force(Mesh::read(&p).unwrap(), ray_count());
    }
}

#[test]
fn kitchen_bvh_matches_brute_force() {
    if let Some(p) = common::kitchen() {
        agree_with_brute_force(Mesh::read(&p).unwrap(), ray_count());
    }
}

#[test]
fn watertight_test_has_no_gaps_on_shared_edges() {
    // Two triangles sharing the diagonal of the unit square; rays through points on the
    // diagonal (and through the shared corners) must hit one of them.
    let mesh = Mesh {
        positions: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]],
        normals: vec![[0.0, 0.0, 1.0]; 4],
        uvs: None,
        albedo: None,
        triangles: vec![[0, 1, 2], [0, 2, 3]],
    };
    let scene = RayScene::new(mesh).unwrap();
    for k in 0..=1000 {
        let s = k as f32 / 1000.0;
        let ray = PreparedRay::new([s, s, 1.0], [0.0, 0.0, -1.0], 0.0, f32::INFINITY).unwrap();
        assert!(scene.occluded(&ray), "a ray through ({s}, {s}) leaked through the shared edge");
        let hit = scene.closest_hit(&ray).unwrap();
        assert!((hit.t - 1.0).abs() < 1e-6);
    }
    assert!(PreparedRay::new([0.0; 3], [0.0; 3], 0.0, 1.0).is_err());
    assert!(PreparedRay::new([f32::NAN, 0.0, 0.0], [0.0, 0.0, 1.0], 0.0, 1.0).is_err());
}
