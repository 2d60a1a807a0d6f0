//! `gilo spectral render`: one scene file, one estimator, written as XYZ and linear-sRGB EXR
//! and a PNG preview. Nothing is written unless the whole render succeeds.

use clap::Args;
use gilo_core::GiloError;
use gilo_spectral::render::estimator::Estimator;
use gilo_spectral::render::film::{Film, RenderSettings, TILE, render};
use gilo_spectral::render::scene::Scene;
use indicatif::ProgressBar;
use serde_json::json;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Options shared by the render commands: the scene and what overrides its defaults.
#[derive(Args, Clone)]
pub struct SceneOptions {
    /// Scene file (JSON).
    pub scene: PathBuf,
    /// Image size WxH (default: the scene's).
    #[arg(long)]
    pub size: Option<String>,
    /// Surface vertices per path (default: the scene's).
    #[arg(long)]
    pub max_depth: Option<usize>,
    /// Seed of every random choice.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

impl SceneOptions {
    /// Reads the scene and applies the size override; returns it with the depth to use.
    pub fn load(&self) -> Result<(Scene, usize), GiloError> {
        let mut scene = Scene::read(&self.scene)?;
        if let Some(s) = &self.size {
            scene.size = crate::args::parse_size(s)?;
        }
        let depth = self.max_depth.unwrap_or(scene.max_depth);
        if depth == 0 {
            return Err(GiloError::InvalidArgument("--max-depth must be at least 1".into()));
        }
        Ok((scene, depth))
    }
}

/// `gilo spectral render` arguments.
#[derive(Args)]
pub struct RenderArgs {
    #[command(flatten)]
    scene: SceneOptions,
    /// The spectral estimator (the default: the faster exact closed form on the shipped scenes).
    #[arg(long, value_enum, default_value_t = Estimator::Fwd)]
    estimator: Estimator,
    /// Samples per pixel (default: the scene's).
    #[arg(long)]
    spp: Option<u32>,
    /// Output folder: xyz.exr, srgb.exr, preview.png, render.json.
    #[arg(short, long)]
    out: PathBuf,
}

/// Renders with a progress bar over tiles.
pub fn render_with_progress(
    scene: &Scene,
    settings: &RenderSettings,
    spp: u32,
    what: &str,
) -> Result<(Film, f64), GiloError> {
    let (w, h) = scene.size;
    let bar = ProgressBar::new((w.div_ceil(TILE) * h.div_ceil(TILE)) as u64);
    bar.set_message(what.to_string());
    let start = Instant::now();
    let film = render(scene, settings, 0..spp, &|| bar.inc(1));
    bar.finish_and_clear();
    Ok((film?, start.elapsed().as_secs_f64()))
}

/// Writes `xyz.exr`, `srgb.exr` and `preview.png` of a film into `dir`.
pub fn write_film(film: &Film, dir: &Path, stem: &str) -> Result<(), GiloError> {
    std::fs::create_dir_all(dir).map_err(|e| GiloError::Io(e).in_file(dir))?;
    let srgb = film.srgb_image()?;
    film.xyz_image()?.write(&dir.join(format!("{stem}xyz.exr")))?;
    srgb.write(&dir.join(format!("{stem}srgb.exr")))?;
    srgb.write(&dir.join(format!("{stem}preview.png")))
}

/// Runs `gilo spectral render`.
pub fn run(a: RenderArgs) -> Result<(), GiloError> {
    let estimator = a.estimator;
    let (scene, max_depth) = a.scene.load()?;
    let spp = a.spp.unwrap_or(scene.spp);
    if spp == 0 {
        return Err(GiloError::InvalidArgument("--spp must be at least 1".into()));
    }
    let settings = RenderSettings { estimator, max_depth, seed: a.scene.seed };
    let (film, seconds) = render_with_progress(&scene, &settings, spp, estimator.name())?;
    write_film(&film, &a.out, "")?;
    let (w, h) = scene.size;
    let paths = (w * h) as f64 * spp as f64;
    let summary = json!({
        "scene": a.scene.scene.display().to_string(),
        "estimator": estimator.name(),
        "size": [w, h],
        "spp": spp,
        "max_depth": max_depth,
        "seed": a.scene.seed,
        "seconds": seconds,
        "paths_per_second": paths / seconds,
        "threads": rayon::current_num_threads(),
    });
    gilo_report::write_json(&a.out.join("render.json"), &summary)?;
    println!("{summary}");
    Ok(())
}
