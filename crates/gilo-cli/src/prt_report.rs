//! `gilo prt report`: the reference and every operator relit under one map, rendered from one
//! camera side by side with their error images, and the table of floats per vertex, MSE and
//! relative MSE against the reference (over the vertices and channels), relight and
//! precompute times.

use crate::prt::{EnvArgs, SceneArgs, expect_extension, timed_relight};
use clap::Args;
use gilo_core::GiloError;
use gilo_image::colormap::srgb_to_linear;
use gilo_image::colormap::viridis;
use gilo_prt::csv::read_vertex_csv;
use gilo_prt::operator::read_operator;
use gilo_report::html::HtmlPage;
use gilo_scene::camera::Camera;
use gilo_scene::render::{Shading, render};
use serde_json::json;
use std::path::PathBuf;

/// `gilo prt report`.
#[derive(Args)]
pub struct ReportArgs {
    #[command(flatten)]
    scene: SceneArgs,
    #[command(flatten)]
    env: EnvArgs,
    /// The reference per-vertex CSV (`gilo prt reference` under the same map and rotation).
    #[arg(long)]
    reference: PathBuf,
    /// Operator files to compare (transports or projections).
    #[arg(long, required = true, num_args = 1..)]
    operator: Vec<PathBuf>,
    /// Pinhole camera `ex,ey,ez,tx,ty,tz[,fov_y_degrees]` (y up) [default: framing the mesh
    /// without its ground].
    #[arg(long, allow_hyphen_values = true)]
    camera: Option<String>,
    /// Image size of the renders, WxH.
    #[arg(long, default_value = "320x240")]
    size: String,
    /// Output page (.html); the images go into a folder beside it named after it.
    #[arg(short, long)]
    output: PathBuf,
}

/// The report (module docs).
pub fn report(a: ReportArgs) -> Result<(), GiloError> {
    expect_extension(&a.output, "html", "-o")?;
    let (width, height) = crate::args::parse_size(&a.size)?;
    let camera = a.camera.as_deref().map(crate::scene::parse_camera).transpose()?;
    let (scene, name) = a.scene.load()?;
    let image = a.env.read()?;
    let reference = read_vertex_csv(&a.reference)?;
    if reference.len() != scene.vertices() {
        return Err(GiloError::Format(format!(
            "{} rows for the scene's {} vertices",
            reference.len(),
            scene.vertices()
        ))
        .in_file(&a.reference));
    }
    let mesh = scene.mesh();
    let framed: Vec<[f32; 3]> = mesh.positions[..scene.mesh_vertices().max(1).min(mesh.positions.len())].to_vec();
    let bounds = gilo_scene::Mesh { positions: framed, ..Default::default() }.bounds();
    let camera = match camera {
        Some(c) => c,
        None => Camera::framing(bounds, width, height)?,
    };
    let stem = a.output.file_stem().and_then(|s| s.to_str()).unwrap_or("report").to_string();
    let folder = a.output.with_file_name(format!("{stem}_images"));
    std::fs::create_dir_all(&folder).map_err(|e| GiloError::Io(e).in_file(&folder))?;
    let draw = |colours: &[[f32; 3]], file: &str| -> Result<String, GiloError> {
        let r = render(mesh, &camera, width, height, Shading::VertexColours(colours), [0.0; 3])?;
        r.image.write(&folder.join(file))?;
        Ok(format!("{}/{file}", folder.file_name().and_then(|f| f.to_str()).unwrap_or_default()))
    };
    let as_f32 = |v: &[[f64; 3]]| v.iter().map(|c| c.map(|x| x as f32)).collect::<Vec<_>>();
    let peak = reference.iter().flatten().fold(0.0f64, |m, &x| m.max(x)).max(f64::MIN_POSITIVE);
    let mut renders = vec![("reference".to_string(), draw(&as_f32(&reference), "reference.png")?)];
    let mut error_images = Vec::new();
    let mut rows = Vec::new();
    let mut json_rows = Vec::new();
    for (k, path) in a.operator.iter().enumerate() {
        let op = read_operator(path)?;
        scene.check_hash(&op.scene_hash).map_err(|e| e.in_file(path))?;
        let (rgb, env_seconds, relight_seconds) =
            timed_relight(&op, || gilo_prt::operator::prepare_env(&op, &image, a.env.env_rotate))?;
        let (mse, rel_mse) = gilo_prt::operator::vertex_errors(&rgb, &reference);
        let method = op.method().to_string();
        renders.push((method.clone(), draw(&as_f32(&rgb), &format!("method{k}.png"))?));
        // Error image: |error| / (10% of the reference's peak), colour-mapped (viridis, linearised
        // for the sRGB writer).
        let colours: Vec<[f32; 3]> = rgb
            .iter()
            .zip(&reference)
            .map(|(x, r)| {
                let e = (0..3).map(|c| (x[c] - r[c]).abs()).fold(0.0, f64::max) / (0.1 * peak);
                viridis(e.min(1.0) as f32).map(|b| srgb_to_linear(b as f32 / 255.0))
            })
            .collect();
        error_images.push((format!("|error| {method}"), draw(&colours, &format!("error{k}.png"))?));
        let floats = op.method().floats_per_vertex(op.res, op.channels);
        let precompute = op.stats.get("seconds").and_then(|s| s.as_f64());
        rows.push(vec![
            method.clone(),
            floats.to_string(),
            format!("{mse:.4e}"),
            format!("{rel_mse:.4e}"),
            format!("{:.3} ms", 1e3 * relight_seconds),
            format!("{:.3} ms", 1e3 * env_seconds),
            precompute.map_or("—".into(), |s| format!("{s:.2} s")),
        ]);
        json_rows.push(json!({"operator": path.display().to_string(), "method": method, "floats_per_vertex": floats,
                              "mse": mse, "rel_mse": rel_mse, "relight_seconds": relight_seconds,
                              "env_seconds": env_seconds, "precompute_seconds": precompute}));
    }
    let mut page = HtmlPage::new(&format!("PRT: {name} under {}", a.env.env.display()));
    page.heading("Renders")
        .paragraph(&format!(
            "{} vertices, rotation {}°. Each image is the per-vertex exit radiance, interpolated over the triangles.",
            scene.vertices(),
            a.env.env_rotate
        ))
        .images(&renders.iter().map(|(c, p)| (c.as_str(), p.as_str())).collect::<Vec<_>>())
        .subheading("Error: the largest channel's |method − reference| over 10% of the reference's peak")
        .images(&error_images.iter().map(|(c, p)| (c.as_str(), p.as_str())).collect::<Vec<_>>())
        .heading("Table")
        .table(&["method", "floats / vertex", "MSE", "relative MSE", "relight", "env prep", "precompute"], &rows);
    page.write(&a.output)?;
    println!("{}", json!({"output": a.output.display().to_string(), "rows": json_rows}));
    Ok(())
}
