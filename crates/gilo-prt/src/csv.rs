//! The per-vertex CSV (an interface): the header `x,y,z,nx,ny,nz,r,g,b`, then one line per
//! vertex of the scene (the mesh as loaded, in file order, then the ground's), a split atlas
//! vertex repeating its position. Values are written in Rust's shortest round-trip form.

use gilo_core::io::write_atomically;
use gilo_core::{GiloError, Result};
use gilo_scene::Mesh;
use std::fmt::Write as _;
use std::path::Path;

/// The header line.
pub const HEADER: &str = "x,y,z,nx,ny,nz,r,g,b";

/// Writes one line per vertex of `mesh` with its RGB value, atomically; refuses non-finite values.
pub fn write_vertex_csv(path: &Path, mesh: &Mesh, rgb: &[[f64; 3]]) -> Result<()> {
    if rgb.len() != mesh.positions.len() {
        return Err(GiloError::Dimension(format!("{} values for {} vertices", rgb.len(), mesh.positions.len())));
    }
    if let Some(v) = rgb.iter().position(|c| c.iter().any(|x| !x.is_finite())) {
        return Err(GiloError::NonFinite(format!("vertex {v} has radiance {:?}", rgb[v])).in_file(path));
    }
    let mut text = String::with_capacity(64 * rgb.len());
    text.push_str(HEADER);
    text.push('\n');
    for ((p, n), c) in mesh.positions.iter().zip(&mesh.normals).zip(rgb) {
        let _ = writeln!(text, "{},{},{},{},{},{},{},{},{}", p[0], p[1], p[2], n[0], n[1], n[2], c[0], c[1], c[2]);
    }
    write_atomically(path, text.as_bytes())
}

/// Reads the RGB column of a per-vertex CSV; errors name the file.
pub fn read_vertex_csv(path: &Path) -> Result<Vec<[f64; 3]>> {
    let text = std::fs::read_to_string(path).map_err(|e| GiloError::Io(e).in_file(path))?;
    let mut lines = text.lines();
    if lines.next().map(str::trim) != Some(HEADER) {
        return Err(GiloError::Format(format!("the first line must be \"{HEADER}\"")).in_file(path));
    }
    lines
        .enumerate()
        .map(|(i, line)| {
            let v: Vec<f64> = line
                .split(',')
                .map(|s| s.trim().parse::<f64>())
                .collect::<Result<_, _>>()
                .map_err(|_| GiloError::Format(format!("line {}: not nine numbers", i + 2)).in_file(path))?;
            match v[..] {
                [_, _, _, _, _, _, r, g, b] if [r, g, b].iter().all(|x| x.is_finite()) => Ok([r, g, b]),
                _ => Err(GiloError::Format(format!("line {}: not nine finite numbers", i + 2)).in_file(path)),
            }
        })
        .collect()
}
