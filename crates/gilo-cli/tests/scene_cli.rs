//! `gilo bench scene` and `gilo scene atlas|render` end to end, and bad input giving exit 2
//! with the file named and no output file.

mod common;
use common::{assert_rejected, dir, gilo, json};
use gilo_image::Image;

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

#[test]
fn scene_render_draws_albedo_or_a_lightmap() {
    if !std::path::Path::new(BUNNY).exists() {
        return;
    }
    let d = dir("scene-render");
    let png = d.join("bunny.png").display().to_string();
    let row = json(&gilo(&["scene", "render", BUNNY, "--size", "80x60", "-o", &png]));
    assert_eq!(row["shading"], "vertex-albedo");
    assert!(row["covered_pixels"].as_u64().unwrap() > 80 * 60 / 10, "the default camera frames the mesh: {row}");
    assert_eq!(Image::read(std::path::Path::new(&png)).unwrap().width, 80);
    // A constant lightmap on the atlas renders as exactly that colour wherever the mesh is seen.
    let atlas = d.join("atlas.obj").display().to_string();
    json(&gilo(&["scene", "atlas", BUNNY, "--res", "128", "-o", &atlas]));
    let lightmap = d.join("lightmap.exr");
    Image::from_data(128, 128, 3, [0.25f32, 0.5, 0.75].repeat(128 * 128)).unwrap().write(&lightmap).unwrap();
    let exr = d.join("lit.exr");
    let camera = "0.1,0.15,0.35,0,0.1,0,40";
    let row = json(&gilo(&[
        "scene",
        "render",
        &atlas,
        "--lightmap",
        &lightmap.display().to_string(),
        "--camera",
        camera,
        "--size",
        "64x48",
        "-o",
        &exr.display().to_string(),
    ]));
    assert_eq!((row["shading"].as_str(), row["camera"]["fov_y_deg"].as_f64()), (Some("lightmap"), Some(40.0)));
    let img = Image::read(&exr).unwrap();
    let lit = img.data.chunks_exact(3).filter(|p| p != &[0.0; 3]).collect::<Vec<_>>();
    assert!(lit.len() > 100, "{} pixels see the bunny", lit.len());
    assert_eq!(lit.len() as u64, row["covered_pixels"].as_u64().unwrap());
    assert!(lit.iter().all(|p| p.iter().zip([0.25, 0.5, 0.75]).all(|(a, b)| (a - b).abs() < 1e-6)), "{:?}", lit[0]);
}

#[test]
fn scene_render_rejects_bad_input() {
    let d = dir("scene-render-bad");
    let nan = d.join("nan.obj");
    std::fs::write(&nan, "v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    let plain = d.join("plain.obj");
    std::fs::write(&plain, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    let bad_exr = d.join("bad.exr");
    std::fs::write(&bad_exr, "not an exr").unwrap();
    let nan_exr = d.join("nan_lightmap.exr");
    Image::from_data(2, 2, 3, vec![f32::NAN; 12]).unwrap().write(&nan_exr).unwrap();
    let [nan, plain, bad_exr, nan_exr, missing] =
        [nan, plain, bad_exr, nan_exr, d.join("missing.obj")].map(|p| p.display().to_string());
    let out = d.join("out.png");
    let o = out.display().to_string();
    let r = |extra: &[&str], mesh: &str| -> Vec<String> {
        let mut v: Vec<String> = vec!["scene".into(), "render".into(), mesh.into(), "-o".into(), o.clone()];
        v.extend(extra.iter().map(|s| s.to_string()));
        v
    };
    let owned = [
        (r(&[], &missing), "missing.obj"),
        (r(&[], &nan), "nan.obj"),
        (r(&["--camera", "0,0,1,0,0"], &plain), "--camera"),
        (r(&["--camera", "0,0,1,0,0,0,nan"], &plain), "--camera"),
        (r(&["--camera", "1,1,1,1,1,1"], &plain), "--camera"),
        (r(&["--camera", "0,0,1,0,0,0,200"], &plain), "--camera"),
        (r(&["--size", "0x10"], &plain), "0x10"),
        (vec!["scene".into(), "render".into(), plain.clone(), "-o".into(), "out.jpg".into()], "out.jpg"),
        (r(&["--lightmap", &bad_exr], &plain), "bad.exr"),
        (r(&["--lightmap", &nan_exr], &plain), "nan_lightmap.exr"),
    ];
    let cases: Vec<(Vec<&str>, &str)> =
        owned.iter().map(|(a, n)| (a.iter().map(String::as_str).collect(), *n)).collect();
    assert_rejected(&cases, &out, &d);
    // A mesh without UVs cannot take a lightmap: the mesh is named.
    let good_exr = d.join("ok.exr");
    Image::from_data(2, 2, 3, vec![0.5; 12]).unwrap().write(&good_exr).unwrap();
    let cases = vec![(
        vec!["scene", "render", plain.as_str(), "--lightmap", good_exr.to_str().unwrap(), "-o", o.as_str()],
        "plain.obj",
    )];
    assert_rejected(&cases, &out, &d);
}
