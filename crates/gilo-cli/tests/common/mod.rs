//! Helpers shared by the end-to-end tests of the `gilo` binary.

// Each test binary compiles this module and uses a subset of it.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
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

/// Runs every `(args, needle)` bad-input case and checks each one: exit code 2, a message on
/// stderr that contains `needle` (the file or the option at fault), no panic, no `out` file,
/// and, after all of them, no temporary file left in `dir`.
pub fn assert_rejected(cases: &[(Vec<&str>, &str)], out: &Path, dir: &Path) {
    for (args, needle) in cases {
        let o = gilo(args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: stderr lacks {needle:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        assert!(!out.exists(), "{args:?} left an output file");
    }
    let leftovers = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp"))
        .count();
    assert_eq!(leftovers, 0, "temporary files left behind");
}
