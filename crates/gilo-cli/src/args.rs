//! Shared argument parsing and file helpers for the subcommands.

use gilo_core::io::read_mixture;
use gilo_core::{GiloError, Mixture};
use std::path::Path;

/// Parses a comma-separated list, naming `what` in the error.
pub fn parse_list<T: std::str::FromStr>(text: &str, what: &str) -> Result<Vec<T>, GiloError> {
    text.split(',')
        .map(|s| {
            s.trim()
                .parse::<T>()
                .map_err(|_| GiloError::InvalidArgument(format!("{what}: cannot parse \"{s}\" in \"{text}\"")))
        })
        .collect()
}

/// Reads a mixture file; errors name the file.
pub fn load(path: &Path) -> Result<Mixture, GiloError> {
    read_mixture(path)
}

/// Reads a JSON file into a value; errors name the file.
pub fn load_json(path: &Path) -> Result<serde_json::Value, GiloError> {
    let bytes = std::fs::read(path).map_err(|e| GiloError::Io(e).in_file(path))?;
    serde_json::from_slice(&bytes).map_err(|e| GiloError::Format(format!("invalid JSON: {e}")).in_file(path))
}

/// The file name of a path, for provenance records.
pub fn name(path: &Path) -> String {
    path.display().to_string()
}

/// The process's peak resident memory in MiB (Linux `VmHWM`), or `None` where unavailable.
pub fn peak_rss_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

/// Parses `WxH` (both ≥ 1).
pub fn parse_size(text: &str) -> Result<(u32, u32), GiloError> {
    let bad = || GiloError::InvalidArgument(format!("size \"{text}\" must look like 256x128"));
    let (w, h) = text.split_once(['x', 'X']).ok_or_else(bad)?;
    let (w, h): (u32, u32) = (w.trim().parse().map_err(|_| bad())?, h.trim().parse().map_err(|_| bad())?);
    if w == 0 || h == 0 {
        return Err(bad());
    }
    Ok((w, h))
}
