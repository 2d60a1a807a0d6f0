//! `gilo scene atlas|render`: lightmap atlases for meshes, and the CPU reference render of a
//! mesh with a lightmap or its per-vertex albedo.

use crate::args::{parse_list, parse_size};
use clap::{Args, Subcommand};
use gilo_core::GiloError;
use gilo_image::Image;
use gilo_scene::Mesh;
use gilo_scene::atlas::{Atlas, AtlasSource};
use gilo_scene::camera::{Camera, DEFAULT_FOV_Y_DEG};
use gilo_scene::obj_write::write_obj;
use gilo_scene::render::{Lightmap, Shading, headlight_colours, render as scene_render};
use serde_json::json;
use std::path::PathBuf;
use std::time::Instant;

/// The `gilo scene` subcommands.
#[derive(Subcommand)]
pub enum SceneCommand {
    /// Writes the mesh with a lightmap atlas as its `vt`: its own UVs when they already form a
    /// valid atlas at the resolution, else a generated one (uvunwrap).
    Atlas(AtlasArgs),
    /// Renders the mesh on the CPU (the reference rasteriser) with a lightmap looked up at its
    /// UVs, or with its per-vertex albedo under a headlight.
    Render(RenderArgs),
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

/// `gilo scene render` arguments.
#[derive(Args)]
pub struct RenderArgs {
    /// Mesh (.obj, .obj.zst, .gltf, .glb); with --lightmap, its UVs are the lightmap's atlas
    /// (as `gilo scene atlas` writes them).
    mesh: PathBuf,
    /// Linear lightmap (.exr, 1, 3 or 4 channels; the first three are RGB), texel (i, j)
    /// centred at ((i+½)/W, (j+½)/H) in UV. Without it, the albedo (or 0.8 grey) times a
    /// headlight term 0.2 + 0.8 |n·ω| per vertex.
    #[arg(long)]
    lightmap: Option<PathBuf>,
    /// Pinhole camera EYE,TARGET[,FOV]: `ex,ey,ez,tx,ty,tz[,fov_y_degrees]` in the mesh's y-up
    /// frame (FOV 45 by default). Without it, the camera frames the mesh's bounding box.
    #[arg(long, allow_hyphen_values = true)]
    camera: Option<String>,
    /// Image size, WxH.
    #[arg(long, default_value = "640x480")]
    size: String,
    /// Output image: .exr (linear RGB) or .png (tone-mapped preview).
    #[arg(short, long)]
    output: PathBuf,
}

/// Runs a `gilo scene` subcommand.
pub fn run(cmd: SceneCommand) -> Result<(), GiloError> {
    match cmd {
        SceneCommand::Atlas(a) => atlas(a),
        SceneCommand::Render(a) => render(a),
    }
}

/// Parses `--camera ex,ey,ez,tx,ty,tz[,fov]`.
pub fn parse_camera(text: &str) -> Result<Camera, GiloError> {
    let v: Vec<f32> = parse_list(text, "--camera")?;
    let fov = match v.len() {
        6 => DEFAULT_FOV_Y_DEG,
        7 => v[6],
        n => {
            return Err(GiloError::InvalidArgument(format!(
                "--camera \"{text}\" has {n} numbers: give EYE,TARGET[,FOV] as ex,ey,ez,tx,ty,tz[,fov]"
            )));
        }
    };
    Camera::look_at([v[0], v[1], v[2]], [v[3], v[4], v[5]], fov)
        .map_err(|e| GiloError::InvalidArgument(format!("--camera \"{text}\": {e}")))
}

fn render(a: RenderArgs) -> Result<(), GiloError> {
    let ext = a.output.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    if !matches!(ext.as_deref(), Some("exr" | "png")) {
        return Err(GiloError::InvalidArgument(format!(
            "-o {}: the output must end in .exr or .png",
            a.output.display()
        )));
    }
    let (width, height) = parse_size(&a.size)?;
    let camera = a.camera.as_deref().map(parse_camera).transpose()?;
    let mesh = Mesh::read(&a.mesh)?;
    let camera = match camera {
        Some(c) => c,
        None => Camera::framing(mesh.bounds(), width, height).map_err(|e| e.in_file(&a.mesh))?,
    };
    let texels = a.lightmap.as_deref().map(Image::read).transpose()?;
    let lightmap = match (&texels, &a.lightmap) {
        (Some(img), Some(path)) => Some(Lightmap::new(img).map_err(|e| e.in_file(path))?),
        _ => None,
    };
    if lightmap.is_some() && mesh.uvs.is_none() {
        return Err(GiloError::Format(
            "the mesh has no texture coordinates for the lightmap (run gilo scene atlas first)".into(),
        )
        .in_file(&a.mesh));
    }
    let colours;
    let shading = match lightmap {
        Some(map) => Shading::Lightmap(map),
        None => {
            colours = headlight_colours(&mesh, camera.eye);
            Shading::VertexColours(&colours)
        }
    };
    let start = Instant::now();
    let rendered = scene_render(&mesh, &camera, width, height, shading, [0.0; 3]).map_err(|e| e.in_file(&a.mesh))?;
    let seconds = start.elapsed().as_secs_f64();
    let covered = rendered.depth.iter().filter(|d| d.is_finite()).count();
    rendered.image.write(&a.output)?;
    let row = json!({
        "mesh": a.mesh.display().to_string(),
        "output": a.output.display().to_string(),
        "size": [width, height],
        "camera": {"eye": camera.eye, "target": camera.target, "fov_y_deg": camera.fov_y_deg},
        "shading": if lightmap.is_some() { "lightmap" } else { "vertex-albedo" },
        "covered_pixels": covered,
        "seconds": seconds,
    });
    println!("{row}");
    Ok(())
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
