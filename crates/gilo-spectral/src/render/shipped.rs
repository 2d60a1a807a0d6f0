//! The two shipped scenes (after the paper's Figs. 25 and 27), embedded so that
//! `gilo spectral demo` runs with no other files: written out, then read like any scene file.

use gilo_core::io::write_atomically;
use gilo_core::{GiloError, Result};
use std::path::{Path, PathBuf};

/// Every file of the shipped scenes, by name (`data/scenes/`).
pub const FILES: [(&str, &[u8]); 7] = [
    ("direct.json", include_bytes!("../../data/scenes/direct.json")),
    ("gi.json", include_bytes!("../../data/scenes/gi.json")),
    ("herpiora.json", include_bytes!("../../data/scenes/herpiora.json")),
    ("textyell.json", include_bytes!("../../data/scenes/textyell.json")),
    ("HERPIORA.BFC", include_bytes!("../../data/scenes/HERPIORA.BFC")),
    ("TEXTYELL.BFC", include_bytes!("../../data/scenes/TEXTYELL.BFC")),
    ("bunny_small.obj", include_bytes!("../../data/scenes/bunny_small.obj")),
];

/// The scene files written by [`write_scenes`].
#[derive(Debug, Clone)]
pub struct ShippedScenes {
    /// Direct light: a fluorescent bunny under a 450 nm (σ 10 nm) source (Fig. 25).
    pub direct: PathBuf,
    /// Global illumination at depth 4: a closed box with two fluorescent walls and white
    /// ones, lit by D65 and a narrow blue source (Fig. 27).
    pub gi: PathBuf,
}

/// Writes [`FILES`] into `dir` (created), atomically each.
pub fn write_scenes(dir: &Path) -> Result<ShippedScenes> {
    std::fs::create_dir_all(dir).map_err(|e| GiloError::Io(e).in_file(dir))?;
    for (name, bytes) in FILES {
        write_atomically(&dir.join(name), bytes)?;
    }
    Ok(ShippedScenes { direct: dir.join("direct.json"), gi: dir.join("gi.json") })
}
