//! JSON and safetensors round trips (exact), streaming writes, atomicity and error messages.

mod common;
use common::*;
use gilo_core::io::{MixtureWriter, read_mixture, write_mixture};
use gilo_core::{GiloError, Mixture};

fn temp_dir(tag: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("gilo-io-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn round_trips_are_exact_in_both_formats() {
    let dir = temp_dir("rt");
    let mut rng = Rng::new(31);
    let mut kernel = random_kernel(&mut rng, 20, 2, 2, 3).unwrap();
    kernel.weights_mut()[0] = 1.0 / 3.0;
    kernel.weights_mut()[1] = -1e-300;
    kernel.meta.insert("provenance".into(), serde_json::json!({"seed": 31}));
    let plain = random_mixture(&mut rng, 5, 1, 1, 0.1, 0.2).unwrap();
    for m in [&kernel, &plain, &Mixture::new(3, 2).unwrap()] {
        for ext in ["json", "safetensors"] {
            let path = dir.join(format!("m.{ext}"));
            write_mixture(&path, m).unwrap();
            let back = read_mixture(&path).unwrap();
            assert_eq!(&back, m, "{ext}");
        }
    }
    // The safetensors crate reads our files: an interoperability check.
    let bytes = std::fs::read(dir.join("m.safetensors")).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    assert_eq!(st.tensor("cov").unwrap().shape(), &[0, 3, 3]);
}

#[test]
fn json_accepts_the_documented_schema() {
    let dir = temp_dir("schema");
    let path = dir.join("k.json");
    std::fs::write(
        &path,
        r#"{"dim": 2, "out_dim": 1, "gaussians": [{"weight": 0.7, "mean": [0.1, 0.2], "cov": [[1.0, 0.1], [0.1, 2.0]]}]}"#,
    )
    .unwrap();
    let m = read_mixture(&path).unwrap();
    assert_eq!((m.dim(), m.out_dim(), m.channels(), m.len()), (2, Some(1), 1, 1));
    assert_eq!(m.lobe(0).cov, &[1.0, 0.1, 0.1, 2.0]);
}

#[test]
fn bad_files_give_errors_naming_the_file_and_problem() {
    let dir = temp_dir("bad");
    let cases = [
        ("trunc.json", r#"{"dim": 2, "gaussians": [{"weight": 1"#, "invalid JSON"),
        ("nospd.json", r#"{"dim": 1, "gaussians": [{"weight": 1, "mean": [0], "cov": [[-1]]}]}"#, "positive definite"),
        (
            "shape.json",
            r#"{"dim": 2, "gaussians": [{"weight": 1, "mean": [0], "cov": [[1,0],[0,1]]}]}"#,
            "mean has 1 entries",
        ),
        ("dim.json", r#"{"dim": 12, "gaussians": []}"#, "outside 1..=8"),
        (
            "chan.json",
            r#"{"dim": 1, "channels": 2, "gaussians": [{"weight": 1, "mean": [0], "cov": [[1]]}]}"#,
            "weight must be 2",
        ),
        ("garbage.safetensors", "not a safetensors file", "invalid safetensors"),
    ];
    for (name, text, needle) in cases {
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        let err = read_mixture(&path).unwrap_err();
        let msg = err.to_string();
        assert!(matches!(err, GiloError::InFile { .. }), "{msg}");
        assert!(msg.contains(name) && msg.contains(needle), "{name}: {msg}");
    }
    assert!(read_mixture(&dir.join("missing.json")).unwrap_err().to_string().contains("missing.json"));
    assert!(read_mixture(&dir.join("x.txt")).is_err());
}

#[test]
fn unfinished_writes_leave_no_file() {
    let dir = temp_dir("atomic");
    for ext in ["json", "safetensors"] {
        let path = dir.join(format!("partial.{ext}"));
        let mut w = MixtureWriter::create(&path, 1, None, 1).unwrap();
        let mut m = Mixture::new(1, 1).unwrap();
        m.push(&[1.0], &[0.0], &[1.0]).unwrap();
        w.push(&m).unwrap();
        let mut bad = m.clone();
        bad.weights_mut()[0] = f64::INFINITY;
        assert!(w.push(&bad).is_err());
        drop(w);
        assert!(!path.exists());
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0, "temporaries are removed");
    }
}
