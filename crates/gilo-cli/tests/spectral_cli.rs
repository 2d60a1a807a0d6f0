//! End-to-end tests of `gilo spectral`: fit a spectrum and a material, print closed-form colours
//! (FWD = BWD), and bad input giving exit 2, a message naming the file, and no output file.

use std::path::Path;

mod common;
use common::{assert_rejected, dir, gilo, json};

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../gilo-spectral/data");

fn ok(out: &std::process::Output) -> String {
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn fit_spectrum_fit_material_and_colour_work_end_to_end() {
    let d = dir("spectral");
    let s = d.join("d65.json").display().to_string();
    let m = d.join("m.json").display().to_string();
    ok(&gilo(&["spectral", "fit-spectrum", &format!("{DATA}/illuminant_D65.csv"), "--gaussians", "12", "-o", &s]));
    let cmf = d.join("cmf.safetensors").display().to_string();
    ok(&gilo(&[
        "spectral",
        "fit-spectrum",
        &format!("{DATA}/cie1931_2deg_cmf.csv"),
        "--target-rel-l2",
        "0.01",
        "-o",
        &cmf,
    ]));
    let info = json(&gilo(&["mix", "info", &cmf]));
    assert_eq!(info["channels"], 3, "one channel per CMF column");
    let printed = ok(&gilo(&["spectral", "fit-material", &format!("{DATA}/HERPIORA.BFC"), "--iters", "400", "-o", &m]));
    assert!(printed.contains("150 floats"), "{printed}");
    let colour = |method: &str, bounces: &str| {
        json(&gilo(&[
            "spectral",
            "colour",
            "--material",
            &m,
            "--illuminant",
            &s,
            "--bounces",
            bounces,
            "--method",
            method,
        ]))
    };
    for k in ["1", "2"] {
        let (fwd, bwd) = (colour("fwd", k), colour("bwd", k));
        for c in 0..3 {
            let (a, b) = (fwd["xyz"][c].as_f64().unwrap(), bwd["xyz"][c].as_f64().unwrap());
            assert!((a - b).abs() <= 1e-10 * b.abs(), "k={k}: {fwd} vs {bwd}");
        }
        assert_eq!(bwd["linear_srgb"].as_array().unwrap().len(), 3);
    }
    // A measured file is fitted on the fly; an embedded illuminant is named.
    let direct =
        json(&gilo(&["spectral", "colour", "--material", &format!("{DATA}/HERPIORA.BFC"), "--illuminant", "D65"]));
    let y = direct["xyz"][1].as_f64().unwrap();
    assert!(y > 0.3 && y < 1.0, "an orange pigment under D65: {direct}");
}

#[test]
fn bad_spectral_input_exits_2_naming_the_file_and_writes_nothing() {
    let d = dir("spectral-bad");
    let write = |name: &str, text: &str| {
        let p = d.join(name);
        std::fs::write(&p, text).unwrap();
        p.display().to_string()
    };
    let bfc = std::fs::read_to_string(format!("{DATA}/HERPIORA.BFC")).unwrap();
    let truncated = write("trunc.BFC", &bfc[..bfc.len() / 2]);
    let nan_matrix = write("nan.csv", "lambda_o,lambda_i,value\n400,400,0.5\n400,410,NaN\n410,400,0\n410,410,0.5\n");
    let out_of_range = write("wide.csv", "lambda,value\n200,1\n500,1\n900,1\n");
    let negative = write("neg.csv", "lambda,value\n400,1\n500,-1\n600,1\n");
    let empty = d.join("empty.json");
    gilo_core::io::write_hybrid(&empty, &gilo_core::hybrid::HybridOperator::empty(1).unwrap()).unwrap();
    let empty = empty.display().to_string();
    let plain = write("plain.json", r#"{"dim": 1, "gaussians": [{"weight": 1, "mean": [500], "cov": [[100]]}]}"#);
    let out = d.join("out.json").display().to_string();
    let good = format!("{DATA}/HERPIORA.BFC");
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["spectral", "fit-material", &truncated, "-o", &out], "trunc.BFC"),
        (vec!["spectral", "fit-material", &nan_matrix, "-o", &out], "nan.csv"),
        (vec!["spectral", "fit-material", "missing.BFC", "-o", &out], "missing.BFC"),
        (vec!["spectral", "fit-material", &good, "--max-floats", "3", "-o", &out], "max-floats"),
        (vec!["spectral", "fit-spectrum", &out_of_range, "--gaussians", "4", "-o", &out], "wide.csv"),
        (vec!["spectral", "fit-spectrum", &negative, "--gaussians", "4", "-o", &out], "neg.csv"),
        (vec!["spectral", "colour", "--material", &empty, "--illuminant", "D65"], "empty.json"),
        (vec!["spectral", "colour", "--material", &plain, "--illuminant", "D65"], "plain.json"),
        (vec!["spectral", "colour", "--material", &empty, "--illuminant", &out_of_range], "wide.csv"),
        (vec!["spectral", "colour", "--material", &empty, "--illuminant", "D65", "--method", "sideways"], "sideways"),
    ];
    assert_rejected(&cases, Path::new(&out), &d);
}

/// The tiny test scene of gilo-spectral (4×3 pixels, depth 2, two fluorescent materials).
const TINY: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../gilo-spectral/tests/tiny_scene.json");

#[test]
fn render_and_compare_write_their_files() {
    let d = dir("spectral-render");
    let out = d.join("render");
    let summary = json(&gilo(&[
        "spectral",
        "render",
        TINY,
        "--estimator",
        "hwss",
        "--spp",
        "2",
        "-o",
        &out.display().to_string(),
    ]));
    assert_eq!(summary["spp"], 2);
    for f in ["xyz.exr", "srgb.exr", "preview.png", "render.json"] {
        assert!(out.join(f).exists(), "{f}");
    }
    let report = d.join("compare");
    ok(&gilo(&[
        "spectral",
        "compare",
        TINY,
        "--time",
        "0.05",
        "--reference-spp",
        "8",
        "--estimators",
        "hwss,bwd-mc",
        "--depths",
        "1,2",
        "-o",
        &report.display().to_string(),
    ]));
    let record: serde_json::Value =
        serde_json::from_slice(&std::fs::read(report.join("report.json")).unwrap()).unwrap();
    assert_eq!(record["estimators"].as_array().unwrap().len(), 2);
    assert!(record["estimators"][0]["spp"].as_u64().unwrap() >= 1);
    assert_eq!(record["time_against_depth"][1]["points"].as_array().unwrap().len(), 2);
    for f in ["report.html", "reference_preview.png", "hwss_de.png", "bwd-mc_preview.png"] {
        assert!(report.join(f).exists(), "{f}");
    }
}

#[test]
fn bad_scene_files_exit_2_naming_the_file() {
    let d = dir("spectral-scene");
    let out = d.join("never");
    let o = out.display().to_string();
    let write = |name: &str, text: &str| {
        let p = d.join(name);
        std::fs::write(&p, text).unwrap();
        p.display().to_string()
    };
    let scene = |objects: &str, emission: &str| {
        format!(
            r#"{{"camera": {{"eye": [0, 1, 2], "target": [0, 0, 0], "width": 2, "height": 2}},
                "materials": {{"grey": {{"reflectance": {{"gaussians": [[100, 550, 80]]}}}}}},
                "objects": [{objects}],
                "lights": [{{"shape": {{"sphere": {{"centre": [0, 2, 0], "radius": 0.2}}}}, "emission": {emission}}}]}}"#
        )
    };
    let quad = r#"{"shape": {"quad": {"corner": [-1, 0, -1], "u": [0, 0, 2], "v": [2, 0, 0]}}, "material": "grey"}"#;
    let good = r#"{"gaussians": [[1, 450, 10]]}"#;
    let missing = write("missing.json", &scene(r#"{"shape": {"mesh": "nowhere.obj"}, "material": "grey"}"#, good));
    let unknown = write("unknown.json", &scene(&quad.replace("grey", "chalk"), good));
    let negative = write("negative.json", &scene(quad, r#"{"gaussians": [[-1, 450, 10]]}"#));
    let nan = write("nan.json", &scene(quad, r#"{"gaussians": [[NaN, 450, 10]]}"#));
    let cases = vec![
        (vec!["spectral", "render", &missing, "-o", &o], "nowhere.obj"),
        (vec!["spectral", "render", &unknown, "-o", &o], "chalk"),
        (vec!["spectral", "render", &negative, "-o", &o], "negative.json"),
        (vec!["spectral", "render", &nan, "-o", &o], "nan.json"),
        (vec!["spectral", "compare", &missing, "--time", "1", "-o", &o], "missing.json"),
    ];
    assert_rejected(&cases, &out, &d);
}
