//! Shared argument parsing and file helpers for the subcommands.

use gilo_core::io::{AtomicFile, read_mixture};
use gilo_core::{GiloError, Mixture};
use std::io::Write;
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

/// Writes a JSON value atomically.
pub fn write_json(path: &Path, value: &serde_json::Value) -> Result<(), GiloError> {
    let text = serde_json::to_string_pretty(value).map_err(|e| GiloError::Format(e.to_string()).in_file(path))?;
    write_text(path, &(text + "\n"))
}

/// Writes text atomically.
pub fn write_text(path: &Path, text: &str) -> Result<(), GiloError> {
    let located = |e: std::io::Error| GiloError::Io(e).in_file(path);
    let mut f = AtomicFile::create(path).map_err(located)?;
    f.write_all(text.as_bytes()).map_err(located)?;
    f.commit().map_err(located)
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

/// The median wall time of `repeats` runs of `f` (at least one), in seconds.
pub fn median_seconds(repeats: usize, mut f: impl FnMut() -> Result<(), GiloError>) -> Result<f64, GiloError> {
    let mut t = Vec::with_capacity(repeats.max(1));
    for _ in 0..repeats.max(1) {
        let start = std::time::Instant::now();
        f()?;
        t.push(start.elapsed().as_secs_f64());
    }
    t.sort_by(f64::total_cmp);
    Ok(t[t.len() / 2])
}
