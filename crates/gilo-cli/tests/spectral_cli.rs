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
