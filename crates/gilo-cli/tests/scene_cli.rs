//! `gilo bench scene` and `gilo scene atlas|render` end to end, and bad input giving exit 2
//! with the file named and no output file.

mod common;
use common::{assert_rejected, dir, gilo, json};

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

const BUNNY: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data/meshes/bunny_small.obj");

#[test]
fn scene_atlas_writes_an_obj_whose_uvs_are_an_atlas() {
    if !std::path::Path::new(BUNNY).exists() {
        return;
    }
    let d = dir("scene-atlas");
    let out = d.join("atlas.obj").display().to_string();
    let row = json(&gilo(&["scene", "atlas", BUNNY, "--res", "256", "-o", &out]));
    assert_eq!((row["source"].as_str(), row["triangles"].as_u64()), (Some("generated"), Some(3674)));
    assert!(row["charts"].as_u64().unwrap() > 1);
    // Its output is an atlas of its own: a second pass keeps the UVs.
    let again = d.join("again.obj").display().to_string();
    let row2 = json(&gilo(&["scene", "atlas", &out, "--res", "256", "-o", &again]));
    assert_eq!((row2["source"].as_str(), &row2["charts"]), (Some("mesh-uvs"), &row["charts"]));
    assert_eq!(std::fs::read(&out).unwrap(), std::fs::read(&again).unwrap());
}

#[test]
fn scene_atlas_rejects_bad_input() {
    let d = dir("scene-atlas-bad");
    let nan = d.join("nan.obj");
    std::fs::write(&nan, "v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    let (nan, missing) = (nan.display().to_string(), d.join("missing.obj").display().to_string());
    let out = d.join("out.obj");
    let o = out.display().to_string();
    let cases = vec![
        (vec!["scene", "atlas", missing.as_str(), "-o", o.as_str()], "missing.obj"),
        (vec!["scene", "atlas", nan.as_str(), "-o", o.as_str()], "nan.obj"),
        (vec!["scene", "atlas", BUNNY, "--res", "4", "-o", o.as_str()], "bunny_small.obj"),
        (vec!["scene", "atlas", BUNNY, "-o", "out.png"], "out.png"),
    ];
    assert_rejected(&cases, &out, &d);
}
