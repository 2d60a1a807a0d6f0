//! Writes a [`Mesh`] as Wavefront OBJ, atomically: `v x y z r g b` (the albedo as vertex
//! colours, an extension that tobj and most tools read), `vt u v` and `vn x y z` per vertex,
//! and `f a/a/a b/b/b c/c/c` per triangle (1-based, one index for all three attributes).
//! Numbers are written in Rust's shortest round-trip form, so reading the file back gives the
//! same f32 bits. UVs are written as stored (row j of a lightmap at v ∈ [j/H, (j+1)/H]; see
//! [`crate::uv_raster`]), not flipped to OBJ's bottom-up image convention.

use crate::mesh::Mesh;
use gilo_core::io::AtomicFile;
use gilo_core::{GiloError, Result};
use std::io::Write;
use std::path::Path;

/// Writes `mesh` to `path` as OBJ (atomically: a buffered temporary file renamed into place).
pub fn write_obj(mesh: &Mesh, path: &Path) -> Result<()> {
    mesh.validate().map_err(|e| e.in_file(path))?;
    let located = |e: std::io::Error| GiloError::Io(e).in_file(path);
    let mut file = AtomicFile::create(path).map_err(located)?;
    write_body(mesh, &mut file).map_err(located)?;
    file.commit().map_err(located)
}

fn write_body(mesh: &Mesh, out: &mut impl Write) -> std::io::Result<()> {
    writeln!(out, "# gilo: {} vertices, {} triangles", mesh.positions.len(), mesh.triangles.len())?;
    for (v, p) in mesh.positions.iter().enumerate() {
        match &mesh.albedo {
            Some(a) => writeln!(out, "v {} {} {} {} {} {}", p[0], p[1], p[2], a[v][0], a[v][1], a[v][2])?,
            None => writeln!(out, "v {} {} {}", p[0], p[1], p[2])?,
        }
    }
    for uv in mesh.uvs.iter().flatten() {
        writeln!(out, "vt {} {}", uv[0], uv[1])?;
    }
    for n in &mesh.normals {
        writeln!(out, "vn {} {} {}", n[0], n[1], n[2])?;
    }
    let has_uvs = mesh.uvs.is_some();
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| i + 1);
        if has_uvs {
            writeln!(out, "f {a}/{a}/{a} {b}/{b}/{b} {c}/{c}/{c}")?;
        } else {
            writeln!(out, "f {a}//{a} {b}//{b} {c}//{c}")?;
        }
    }
    Ok(())
}
