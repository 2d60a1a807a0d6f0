//! `gilo scene atlas|render`: lightmap atlases for meshes, and the CPU reference render of a
//! mesh with a lightmap or its per-vertex albedo.

use clap::{Args, Subcommand};
use gilo_core::GiloError;
use gilo_scene::Mesh;
use gilo_scene::atlas::{Atlas, AtlasSource};
use gilo_scene::obj_write::write_obj;
use serde_json::json;
use std::path::PathBuf;
use std::time::Instant;

/// The `gilo scene` subcommands.
#[derive(Subcommand)]
pub enum SceneCommand {
    /// Writes the mesh with a lightmap atlas as its `vt`: its own UVs when they already form a
    /// valid atlas at the resolution, else a generated one (uvunwrap).
    Atlas(AtlasArgs),
}

/// `gilo scene atlas` arguments.
#[derive(Args)]
pub struct AtlasArgs {
    /// Mesh (.obj, .obj.zst, .gltf, .glb).
    mesh: PathBuf,
    /// Atlas resolution R (an R×R lightmap), with at least 2 texels between charts.
    #[arg(long, default_value_t = 1024)]
    res: u32,
    /// Output OBJ (positions, albedo as vertex colours, atlas UVs, normals).
    #[arg(short, long)]
    output: PathBuf,
}

/// Runs a `gilo scene` subcommand.
pub fn run(cmd: SceneCommand) -> Result<(), GiloError> {
    match cmd {
        SceneCommand::Atlas(a) => atlas(a),
    }
}

fn atlas(a: AtlasArgs) -> Result<(), GiloError> {
    if a.output.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() != Some("obj") {
        return Err(GiloError::InvalidArgument(format!("-o {}: the output must end in .obj", a.output.display())));
    }
    let mesh = Mesh::read(&a.mesh)?;
    let start = Instant::now();
    let atlas = Atlas::new(&mesh, a.res).map_err(|e| e.in_file(&a.mesh))?;
    let check = atlas.check().map_err(|e| e.in_file(&a.mesh))?;
    let seconds = start.elapsed().as_secs_f64();
    write_obj(&atlas.mesh, &a.output)?;
    let row = json!({
        "mesh": a.mesh.display().to_string(),
        "output": a.output.display().to_string(),
        "resolution": a.res,
        "source": match atlas.source { AtlasSource::MeshUvs => "mesh-uvs", AtlasSource::Generated => "generated" },
        "charts": atlas.chart_count,
        "triangles": atlas.mesh.triangles.len(),
        "triangles_left_out": mesh.triangles.len() - atlas.mesh.triangles.len(),
        "utilisation": check.utilisation,
        "seconds": seconds,
    });
    println!("{row}");
    Ok(())
}
