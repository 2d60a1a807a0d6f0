//! Pretty JSON files, written atomically.

use gilo_core::io::write_atomically;
use gilo_core::{GiloError, Result};
use serde::Serialize;
use std::path::Path;

/// Writes `value` as pretty JSON with a final newline, atomically (temporary sibling, fsync,
/// rename); errors name `path`.
pub fn write_json(path: &Path, value: &impl Serialize) -> Result<()> {
    let mut text = serde_json::to_string_pretty(value).map_err(|e| GiloError::Format(e.to_string()).in_file(path))?;
    text.push('\n');
    write_atomically(path, text.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_pretty_json_and_names_the_file_on_error() {
        let dir = std::env::temp_dir().join(format!("gilo-report-json-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("r.json");
        write_json(&path, &serde_json::json!({"a": [1, 2]})).unwrap();
        let back: serde_json::Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
        assert_eq!(back["a"][1], 2);
        let missing = dir.join("no/such/dir/r.json");
        let err = write_json(&missing, &1).unwrap_err().to_string();
        assert!(err.contains("r.json"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
