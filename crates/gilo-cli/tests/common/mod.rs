//! Helpers shared by the end-to-end tests of the `gilo` binary.

use std::path::PathBuf;
use std::process::{Command, Output};

/// Runs `gilo ARGS` with warnings-only logging.
pub fn gilo(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gilo")).args(args).env("GILO_LOG", "warn").output().unwrap()
}

/// A fresh, empty temporary folder for test `tag` of this process.
pub fn dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("gilo-cli-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The JSON summary a successful command printed on stdout.
pub fn json(out: &Output) -> serde_json::Value {
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}
