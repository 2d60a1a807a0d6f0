//! End-to-end tests of the `gilo` binary: every `gilo mix` subcommand on good input, and bad
//! input giving a message that names the file, exit code 2, no panic and no output file.

use std::path::Path;
use std::process::{Command, Output};

mod common;
use common::{assert_rejected, dir, gilo, json};

fn write(d: &Path, name: &str, text: &str) -> String {
    let p = d.join(name);
    std::fs::write(&p, text).unwrap();
    p.display().to_string()
}

const KERNEL: &str = r#"{"dim": 2, "out_dim": 1, "gaussians": [
  {"weight": 0.7, "mean": [0.0, 0.0], "cov": [[1.0, 0.3], [0.3, 0.5]]},
  {"weight": -0.2, "mean": [1.0, 2.0], "cov": [[0.4, 0.0], [0.0, 0.2]]}]}"#;
const INPUT: &str = r#"{"dim": 1, "gaussians": [{"weight": 2.0, "mean": [0.5], "cov": [[0.3]]}]}"#;

fn ok(out: &Output) {
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn every_mix_subcommand_works_end_to_end() {
    let d = dir("ok");
    let (k, g) = (write(&d, "k.json", KERNEL), write(&d, "g.json", INPUT));
    let u = d.join("u.safetensors").display().to_string();
    let applied = gilo(&["mix", "apply", &k, &g, "-o", &u, "--cull-mass", "1e-12"]);
    assert!(applied.status.success(), "{}", String::from_utf8_lossy(&applied.stderr));
    let info = json(&gilo(&["mix", "info", &u]));
    assert_eq!(info["lobes"], 2);
    assert_eq!(info["meta"]["cull"]["pairs_total"], 2);
    let pts = write(&d, "p.json", "[[0.0], [0.5]]");
    let vals = json(&gilo(&["mix", "eval", &u, "--points", &pts]));
    assert_eq!(vals.as_array().unwrap().len(), 2);
    // eval(apply) equals integrate(condition-free path): ∫ u = ∫ K_y · g.
    let ky = d.join("ky.json").display().to_string();
    ok(&gilo(&["mix", "marginal", &k, "--keep", "1", "-o", &ky]));
    let via_inner = json(&gilo(&["mix", "integrate", &ky, &g]))[0].as_f64().unwrap();
    let total: f64 = info["total_mass"][0].as_f64().unwrap();
    assert!((via_inner - total).abs() < 1e-12);
    let slice = d.join("s.json").display().to_string();
    ok(&gilo(&["mix", "condition", &k, "--at", "-0.25", "-o", &slice]));
    assert_eq!(json(&gilo(&["mix", "info", &slice]))["dim"], 1);
    let k12 = d.join("k12.json").display().to_string();
    ok(&gilo(&["mix", "compose", &k, &k, "-o", &k12]));
    let i12 = json(&gilo(&["mix", "info", &k12]));
    assert_eq!((i12["dim"].as_u64(), i12["out_dim"].as_u64(), i12["lobes"].as_u64()), (Some(2), Some(1), Some(4)));
}

#[test]
fn bad_input_exits_2_naming_the_file_and_writes_nothing() {
    let d = dir("bad");
    let k = write(&d, "k.json", KERNEL);
    let g = write(&d, "g.json", INPUT);
    let notspd = write(&d, "notspd.json", r#"{"dim": 1, "gaussians": [{"weight": 1, "mean": [0], "cov": [[0]]}]}"#);
    let trunc = write(&d, "trunc.json", r#"{"dim": 1, "gaussi"#);
    let g2 = write(&d, "g2.json", r#"{"dim": 2, "gaussians": []}"#);
    let badpts = write(&d, "pts.json", "[[1, 2, 3]]");
    let out = d.join("out.json").display().to_string();
    let out_txt = d.join("out.txt").display().to_string();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["mix", "apply", &k, &notspd, "-o", &out], "notspd.json"),
        (vec!["mix", "apply", &trunc, &g, "-o", &out], "trunc.json"),
        (vec!["mix", "apply", &k, &g2, "-o", &out], "g2.json"),
        (vec!["mix", "apply", &k, "missing.json", "-o", &out], "missing.json"),
        (vec!["mix", "apply", &k, &g, "-o", &out, "--cull-mass", "-1"], "cull mass"),
        (vec!["mix", "apply", &k, &g, "-o", "/nonexistent-dir/x.json"], "x.json"),
        (vec!["mix", "compose", &k, &g, "-o", &out], "g.json"),
        (vec!["mix", "condition", &k, "--at", "1,2", "-o", &out], "k.json"),
        (vec!["mix", "condition", &k, "--at", "abc", "-o", &out], "abc"),
        (vec!["mix", "marginal", &k, "--keep", "5", "-o", &out], "k.json"),
        (vec!["mix", "eval", &k, "--points", &badpts], "pts.json"),
        (vec!["mix", "integrate", &k, &g], "dim"),
        (vec!["mix", "info", &g, "--bogus"], "--bogus"),
        (vec!["mix", "apply", &k, &g, "-o", &out_txt], "out.txt"),
    ];
    assert_rejected(&cases, Path::new(&out), &d);
}

#[test]
fn ten_million_output_lobes_stream_in_bounded_memory() {
    let d = dir("big");
    let (kernel, input) = gilo_core::synthetic::apply_bench_case(2, 1, 10_000, 1_000, 5).unwrap();
    let (k, g) = (d.join("k.safetensors"), d.join("g.json"));
    gilo_core::io::write_mixture(&k, &kernel).unwrap();
    gilo_core::io::write_mixture(&g, &input).unwrap();
    let out = d.join("u.safetensors");
    let o = Command::new(env!("CARGO_BIN_EXE_gilo"))
        .args(["mix", "apply", &k.display().to_string(), &g.display().to_string(), "-o", &out.display().to_string()])
        .env("GILO_LOG", "info")
        .output()
        .unwrap();
    let log = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{log}");
    let bytes = std::fs::metadata(&out).unwrap().len();
    assert!(bytes > 10_000_000 * 56, "10^7 lobes of a 2-d mixture: {bytes} bytes");
    let peak: f64 = log
        .split("peak_rss_mib=")
        .nth(1)
        .and_then(|s| s.split_whitespace().next())
        .and_then(|s| s.parse().ok())
        .expect("peak RSS logged");
    let output_mib = bytes as f64 / (1024.0 * 1024.0);
    assert!(peak < 0.5 * output_mib, "peak {peak:.0} MiB for a {output_mib:.0} MiB output");
    let _ = std::fs::remove_dir_all(&d);
}
