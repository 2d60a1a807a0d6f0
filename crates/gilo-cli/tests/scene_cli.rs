//! `gilo bench scene` end to end, and a bad mesh giving exit 2 with the file named.

mod common;
use common::{dir, gilo, json};

#[test]
fn bench_scene_reports_rays_per_second_and_rejects_bad_meshes() {
    let mesh = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data/meshes/bunny_small.obj");
    if std::path::Path::new(mesh).exists() {
        let row = json(&gilo(&["bench", "scene", mesh, "--rays", "2000", "--brute-rays", "20"]));
        assert_eq!(row["triangles"], 3674);
        assert!(row["closest_hit_speedup"].as_f64().unwrap() > 1.0);
    }
    let d = dir("scene-bad");
    let bad = d.join("nan.obj");
    std::fs::write(&bad, "v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    let out = gilo(&["bench", "scene", &bad.display().to_string()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("nan.obj") && !err.contains("panicked"), "{err}");
}
