//! `gilo prt transport|reference|project|relight|report` end to end on tiny inputs, sharded
//! transports merging to the unsharded bytes, and bad input giving exit 2 with the file named
//! and nothing written.

mod common;
use common::{assert_rejected, dir, gilo, json};
use gilo_image::Image;

const BOX: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data/meshes/BoxTextured.glb");

/// A small equirect RGB map with a bright spot, written to `path`.
fn write_env(path: &std::path::Path) {
    let (w, h) = (32u32, 16u32);
    let data = (0..w * h).flat_map(|k| if k == 70 { [50.0, 40.0, 30.0] } else { [0.5, 0.6, 0.8] }).collect();
    Image::from_data(w, h, 3, data).unwrap().write(path).unwrap();
}

fn csv_rows(path: &std::path::Path) -> Vec<String> {
    std::fs::read_to_string(path).unwrap().lines().map(str::to_string).collect()
}

#[test]
fn transport_shards_project_relight_reference_and_report_end_to_end() {
    let d = dir("prt-e2e");
    let p = |name: &str| d.join(name).display().to_string();
    let env = d.join("env.exr");
    write_env(&env);
    let env = env.display().to_string();
    let scene = ["--mesh", BOX, "--ground", "--ground-res", "3"];
    let transport = |extra: &[&str], out: &str| {
        let mut args = vec!["prt", "transport"];
        args.extend(scene);
        args.extend(["--oct-res", "8", "--spp", "2", "--bounces", "1", "--bounce-rays", "8", "-o", out]);
        args.extend(extra);
        json(&gilo(&args))
    };
    let whole = transport(&[], &p("t.safetensors"));
    let vertices = whole["vertices"].as_u64().unwrap() as usize;
    assert_eq!(vertices, 24 + 16);
    for k in 0..3 {
        transport(&["--shard", &format!("{k}/3")], &p(&format!("t{k}.safetensors")));
    }
    json(&gilo(&[
        "reference",
        "merge",
        &p("t2.safetensors"),
        &p("t0.safetensors"),
        &p("t1.safetensors"),
        "-o",
        &p("m.safetensors"),
    ]));
    assert_eq!(std::fs::read(p("t.safetensors")).unwrap(), std::fs::read(p("m.safetensors")).unwrap());

    let mut relit = Vec::new();
    for (method, floats) in [("exact", 64), ("sh:2", 4), ("haar:8", 16), ("gauss2d:1", 6)] {
        let op = p(&format!("{}.safetensors", method.replace(':', "")));
        let row =
            json(&gilo(&["prt", "project", &p("t.safetensors"), "--method", method, "--iterations", "20", "-o", &op]));
        assert_eq!(row["floats_per_vertex"], floats);
        let out = p(&format!("{}.csv", method.replace(':', "")));
        let mut args = vec!["prt", "relight", "--operator", &op];
        args.extend(scene);
        args.extend(["--env", &env, "-o", &out]);
        let row = json(&gilo(&args));
        assert_eq!(row["method"], method);
        assert!(row["relight_seconds"].as_f64().unwrap() >= 0.0);
        let rows = csv_rows(std::path::Path::new(&out));
        assert_eq!((rows.len(), rows[0].as_str()), (vertices + 1, "x,y,z,nx,ny,nz,r,g,b"));
        relit.push(op);
    }
    let (reference_out, lightmap) = (p("ref.csv"), p("ref.exr"));
    let mut args = vec!["prt", "reference"];
    args.extend(scene);
    args.extend(["--env", &env, "--spp", "32", "-o", &reference_out, "--lightmap", &lightmap, "--res", "64"]);
    let row = json(&gilo(&args));
    assert!(row["noise_rel_mse"].as_f64().unwrap() > 0.0);
    assert_eq!(csv_rows(std::path::Path::new(&reference_out)).len(), vertices + 1);
    assert_eq!(Image::read(std::path::Path::new(&lightmap)).unwrap().width, 64);
    assert!(d.join("ref.obj").exists());

    let page = p("report.html");
    let mut args = vec!["prt", "report"];
    args.extend(scene);
    args.extend(["--env", &env, "--reference", &reference_out, "--size", "64x48", "-o", &page, "--operator"]);
    args.extend(relit.iter().map(String::as_str));
    let row = json(&gilo(&args));
    assert_eq!(row["rows"].as_array().unwrap().len(), 4);
    let html = std::fs::read_to_string(&page).unwrap();
    assert!(html.contains("relative MSE") && html.contains("haar:8") && d.join("report_images/error3.png").exists());
}

#[test]
fn prt_rejects_bad_input_with_exit_2_naming_the_file() {
    let d = dir("prt-bad");
    let p = |name: &str| d.join(name).display().to_string();
    std::fs::write(d.join("flat.obj"), "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n").unwrap();
    std::fs::write(d.join("fan.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 -1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\nf 1 2 5\n")
        .unwrap();
    std::fs::write(d.join("nan.obj"), "v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    std::fs::write(d.join("tri.obj"), "v 0 0 0\nv 1 0 0\nv 0 0 -1\nf 1 3 2\n").unwrap();
    Image::from_data(8, 4, 2, vec![1.0; 64]).unwrap().write(&d.join("two.exr")).unwrap();
    let mut nan = vec![1.0f32; 96];
    nan[40] = f32::NAN;
    Image::from_data(8, 4, 3, nan).unwrap().write(&d.join("nanenv.exr")).unwrap();
    write_env(&d.join("env.exr"));
    let (tri, env) = (p("tri.obj"), p("env.exr"));
    let t = p("t6.safetensors");
    json(&gilo(&["prt", "transport", "--mesh", &tri, "--oct-res", "6", "--spp", "1", "-o", &t]));
    let out = d.join("out.safetensors");
    let o = out.display().to_string();
    let transport_of = |mesh: &str| -> Vec<String> {
        ["prt", "transport", "--mesh", mesh, "--oct-res", "4", "-o", &o].map(String::from).to_vec()
    };
    let cases: Vec<(Vec<String>, &str)> = vec![
        (transport_of(&p("flat.obj")), "flat.obj"),
        (transport_of(&p("fan.obj")), "fan.obj"),
        (transport_of(&p("nan.obj")), "nan.obj"),
        (["prt", "project", &t, "--method", "haar:4", "-o", &o].map(String::from).to_vec(), "t6.safetensors"),
        (
            ["prt", "project", &p("missing.safetensors"), "--method", "sh:2", "-o", &o].map(String::from).to_vec(),
            "missing.safetensors",
        ),
    ];
    let cases: Vec<(Vec<&str>, &str)> =
        cases.iter().map(|(a, n)| (a.iter().map(String::as_str).collect(), *n)).collect();
    assert_rejected(&cases, &out, &d);
    // An interior built as a triangle soup is accepted when asked for.
    let fan = p("fan.obj");
    let soup = p("soup.safetensors");
    json(&gilo(&["prt", "transport", "--mesh", &fan, "--allow-non-manifold", "--oct-res", "2", "-o", &soup]));
    let csv = d.join("out.csv");
    let c = csv.display().to_string();
    let relight = |mesh: &str, env: &str, ground: bool| -> Vec<String> {
        let mut a: Vec<String> =
            ["prt", "relight", "--operator", &t, "--mesh", mesh, "--env", env, "-o", &c].map(String::from).to_vec();
        if ground {
            a.push("--ground".into());
        }
        a
    };
    let reference = |env: &str| -> Vec<String> {
        ["prt", "reference", "--mesh", &tri, "--env", env, "--spp", "4", "-o", &c].map(String::from).to_vec()
    };
    let cases: Vec<(Vec<String>, &str)> = vec![
        (relight(&tri, &p("two.exr"), false), "two.exr"),
        (relight(&tri, &p("nanenv.exr"), false), "nanenv.exr"),
        (relight(&tri, &env, true), "t6.safetensors"),
        (relight(BOX, &env, false), "t6.safetensors"),
        (reference(&p("two.exr")), "two.exr"),
        (reference(&p("nanenv.exr")), "nanenv.exr"),
    ];
    let cases: Vec<(Vec<&str>, &str)> =
        cases.iter().map(|(a, n)| (a.iter().map(String::as_str).collect(), *n)).collect();
    assert_rejected(&cases, &csv, &d);
}

/// `gilo prt env`: a shared map fitted, its written mixture's energy inside the square against
/// the map's, relighting with it, and bad input exiting 2 with the file named, nothing written.
#[test]
fn env_fit_keeps_energy_relights_and_rejects_bad_input() {
    let d = dir("prt-env");
    let p = |name: &str| d.join(name).display().to_string();
    let map = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data/envmaps/studio.exr");
    let g = p("g.json");
    let fit = ["prt", "env", map, "--env-rotate", "-20", "--gaussians", "3", "--res", "16", "--iters", "60"];
    let row = json(&gilo(&[&fit[..], &["-o", &g]].concat()));
    let m = gilo_core::io::read_mixture(std::path::Path::new(&g)).unwrap();
    let image = Image::read(std::path::Path::new(map)).unwrap();
    let energy = gilo_prt::envsample::EnvSampler::new(&image, -20.0).unwrap().integral();
    let mass = gilo_prt::envfit::mass_in_square(&m).unwrap();
    for c in 0..3 {
        let rel = 4.0 * std::f64::consts::PI * mass[c] / energy[c] - 1.0;
        assert!(rel.abs() < 0.01, "channel {c}: {rel} ({row})");
    }
    let provenance = &m.meta["provenance"];
    assert_eq!(provenance["env_rotate_deg"], -20.0);
    assert_eq!(provenance["source_lobe"].as_array().unwrap().len(), m.len());
    assert!(row["stats"]["brightest_distance_texels"].as_f64().unwrap() <= 1.0, "{row}");
    // The same lobes on one thread.
    let g1 = p("g1.json");
    let one = std::process::Command::new(env!("CARGO_BIN_EXE_gilo"))
        .args([&fit[..], &["-o", &g1]].concat())
        .env("RAYON_NUM_THREADS", "1")
        .env("GILO_LOG", "warn")
        .output()
        .unwrap();
    assert!(one.status.success(), "{}", String::from_utf8_lossy(&one.stderr));
    let lobes = |path: &str| {
        let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
        v["gaussians"].clone()
    };
    assert_eq!(lobes(&g), lobes(&g1), "the fit depends on the thread count");
    // Relighting with the mixture.
    std::fs::write(d.join("tri.obj"), "v 0 0 0\nv 1 0 0\nv 0 0 -1\nf 1 3 2\n").unwrap();
    let (tri, t, csv) = (p("tri.obj"), p("t.safetensors"), p("v.csv"));
    json(&gilo(&["prt", "transport", "--mesh", &tri, "--oct-res", "8", "--spp", "1", "-o", &t]));
    json(&gilo(&["prt", "relight", "--operator", &t, "--mesh", &tri, "--env", &g, "-o", &csv]));
    assert_eq!(csv_rows(std::path::Path::new(&csv)).len(), 4);
    // Bad input.
    Image::from_data(8, 4, 2, vec![1.0; 64]).unwrap().write(&d.join("two.exr")).unwrap();
    std::fs::write(d.join("junk.exr"), "not an image").unwrap();
    let out = d.join("out.json");
    let o = out.display().to_string();
    let (two, junk, csv2) = (p("two.exr"), p("junk.exr"), p("w.csv"));
    let (missing, txt, junk_json) = (p("missing.exr"), p("out.txt"), p("junk.json"));
    std::fs::write(&junk_json, "{").unwrap();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["prt", "env", &two, "--gaussians", "3", "-o", &o], "two.exr"),
        (vec!["prt", "env", &junk, "--gaussians", "3", "-o", &o], "junk.exr"),
        (vec!["prt", "env", &missing, "--gaussians", "3", "-o", &o], "missing.exr"),
        (vec!["prt", "env", map, "--gaussians", "3", "-o", &txt], "out.txt"),
        (vec!["prt", "env", map, "--gaussians", "0", "--res", "8", "-o", &o], "lobe budget"),
        (vec!["prt", "env", map, "--gaussians", "3", "--res", "1", "-o", &o], "grid"),
    ];
    assert_rejected(&cases, &out, &d);
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["prt", "relight", "--operator", &t, "--mesh", &tri, "--env", &g, "--env-rotate", "5", "-o", &csv2],
            "g.json",
        ),
        (vec!["prt", "relight", "--operator", &t, "--mesh", &tri, "--env", &junk_json, "-o", &csv2], "junk.json"),
    ];
    assert_rejected(&cases, &d.join("w.csv"), &d);
}

/// `gilo prt fit` and `gilo prt relight --operator K`: a 4D kernel fitted on the built-in scene,
/// relit from a fitted environment into a CSV and a lightmap, and bad input exiting 2 with the
/// file named and nothing written.
#[test]
fn kernel_fit_relights_and_rejects_bad_input() {
    let d = dir("prt-kernel");
    let p = |name: &str| d.join(name).display().to_string();
    let scene = ["--scene", "plane-occluders", "--ground-res", "8"];
    let t = p("t.safetensors");
    json(&gilo(&[&["prt", "transport"], &scene[..], &["--oct-res", "8", "--spp", "1", "-o", &t]].concat()));
    let k = p("k.safetensors");
    let fit = |extra: &[&str], out: &str| {
        json(&gilo(
            &[&["prt", "fit", &t], &scene[..], &["--floats-per-vertex", "12", "--atlas-res", "64", "-o", out], extra]
                .concat(),
        ))
    };
    let row = fit(&["--iters", "60"], &k);
    let f = row["floats_per_vertex"].as_f64().unwrap();
    assert!((f - 12.0).abs() < 1.0, "floats per vertex {f}");
    assert!(row["stats"]["slice_rel_mse"].as_f64().unwrap() < 1.0);
    write_env(&d.join("env.exr"));
    let g = p("g.json");
    json(&gilo(&["prt", "env", &p("env.exr"), "--gaussians", "6", "--iters", "60", "--linear-iters", "20", "-o", &g]));
    let csv = p("k.csv");
    let lightmap = p("k.exr");
    let relit = json(&gilo(
        &[
            &["prt", "relight", "--operator", &k],
            &scene[..],
            &["--env", &g, "--cull-mass", "1e-9", "-o", &csv],
            &["--lightmap", &lightmap],
        ]
        .concat(),
    ));
    assert_eq!(relit["method"], "kernel");
    assert!(
        relit["stats"]["cull"]["pairs_kept"].as_u64().unwrap()
            <= relit["stats"]["cull"]["pairs_total"].as_u64().unwrap()
    );
    let rows = csv_rows(&d.join("k.csv"));
    assert_eq!(rows.len(), 1 + relit["vertices"].as_u64().unwrap() as usize);
    let image = Image::read(&d.join("k.exr")).unwrap();
    assert_eq!((image.width, image.height), (64, 64));
    assert!(image.data.iter().all(|v| v.is_finite()) && image.data.iter().any(|&v| v > 0.0));

    let out = d.join("bad.safetensors");
    let o = out.display().to_string();
    std::fs::write(d.join("junk.safetensors"), b"not a transport").unwrap();
    let other = p("other.safetensors");
    json(&gilo(&[
        "prt",
        "transport",
        "--scene",
        "plane-occluders",
        "--ground-res",
        "4",
        "--oct-res",
        "4",
        "-o",
        &other,
    ]));
    let fit_args = |transport: &str, extra: &[&str]| -> Vec<String> {
        [&["prt", "fit", transport], &scene[..], &["--atlas-res", "64", "-o", &o], extra]
            .concat()
            .iter()
            .map(|s| s.to_string())
            .collect()
    };
    let cases: Vec<(Vec<String>, &str)> = vec![
        (fit_args(&p("junk.safetensors"), &["--floats-per-vertex", "9"]), "junk.safetensors"),
        (fit_args(&other, &["--floats-per-vertex", "9"]), "other.safetensors"),
        (fit_args(&p("missing.safetensors"), &["--floats-per-vertex", "9"]), "missing.safetensors"),
    ];
    let cases: Vec<(Vec<&str>, &str)> =
        cases.iter().map(|(a, n)| (a.iter().map(String::as_str).collect(), *n)).collect();
    assert_rejected(&cases, &out, &d);
    let bad_csv = d.join("bad.csv");
    let b = bad_csv.display().to_string();
    let relight = |env: &str, scene: &[&str]| -> Vec<String> {
        [&["prt", "relight", "--operator", &k], scene, &["--env", env, "-o", &b]]
            .concat()
            .iter()
            .map(|s| s.to_string())
            .collect()
    };
    let cases: Vec<(Vec<String>, &str)> = vec![
        (relight(&g, &["--scene", "plane-occluders", "--ground-res", "4"]), "k.safetensors"),
        (relight(&p("junk.safetensors"), &scene), "junk.safetensors"),
    ];
    let cases: Vec<(Vec<&str>, &str)> =
        cases.iter().map(|(a, n)| (a.iter().map(String::as_str).collect(), *n)).collect();
    assert_rejected(&cases, &bad_csv, &d);
}
