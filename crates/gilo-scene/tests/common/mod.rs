//! Paths of the real meshes the tests use.

// Each test binary compiles this module and uses a subset of it.
#![allow(dead_code)]

use std::path::PathBuf;

/// A mesh from the shared data folder beside the checkout, if present.
pub fn shared_mesh(name: &str) -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/meshes").join(name);
    if !p.exists() {
        eprintln!("{} is absent: skipping that mesh", p.display());
        return None;
    }
    Some(p)
}

/// obvhs 0.4's `assets/kitchen.obj.zst` (57k triangles) from the cargo registry, if present.
pub fn kitchen() -> Option<PathBuf> {
    let home = std::env::var_os("CARGO_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cargo")))?;
    let found = std::fs::read_dir(home.join("registry/src")).ok()?.filter_map(|e| e.ok()).find_map(|index| {
        let mut versions: Vec<PathBuf> = std::fs::read_dir(index.path())
            .ok()?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.starts_with("obvhs-0.4")))
            .map(|p| p.join("assets/kitchen.obj.zst"))
            .filter(|p| p.exists())
            .collect();
        versions.sort();
        versions.pop()
    });
    if found.is_none() {
        eprintln!("obvhs's kitchen.obj.zst is not in the cargo registry: skipping it");
    }
    found
}
