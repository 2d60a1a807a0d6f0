//! `gilo prt fit` and the kernel branch of `gilo prt relight`: the 4D transport kernel of each
//! lightmap chart (gilo_prt::kernel_fit), relit in closed form with one masked splat
//! (gilo_prt::kernel).

use crate::mix::CullArgs;
use crate::prt::{EnvArgs, SceneArgs, expect_extension, progress_bar};
use clap::Args;
use gilo_core::{GiloError, Mixture};
use gilo_prt::charts::ChartAtlas;
use gilo_prt::envfit::{EnvFitOptions, fit_env};
use gilo_prt::kernel::{TransportKernel, read_kernel, write_kernel};
use gilo_prt::kernel_fit::{Checkpointing, KernelFitOptions, KernelSize, fit_kernel};
use gilo_prt::operator::{OperatorData, read_operator};
use gilo_raster::render::Backend;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Default lightmap atlas resolution of a kernel fit.
pub const DEFAULT_ATLAS_RES: u32 = 128;

/// `gilo prt fit`.
#[derive(Args)]
pub struct KernelFitArgs {
    /// Transport file (`gilo prt transport`).
    transport: PathBuf,
    #[command(flatten)]
    scene: SceneArgs,
    /// Kernel size in floats per scene vertex (a 4D lobe is 14 + C floats), split over the
    /// charts by their vertex counts.
    #[arg(long, conflicts_with = "target_rel_mse", required_unless_present = "target_rel_mse")]
    floats_per_vertex: Option<f64>,
    /// Instead: grow each chart until its slices' relative MSE falls to E (at most 5 lobes per
    /// vertex).
    #[arg(long)]
    target_rel_mse: Option<f64>,
    /// Lightmap atlas resolution N the charts are fitted on (relight splats at this N).
    #[arg(long, default_value_t = DEFAULT_ATLAS_RES)]
    atlas_res: u32,
    /// Fitter iterations per chart.
    #[arg(long, default_value_t = gilo_prt::kernel_fit::DEFAULT_ITERATIONS)]
    iters: usize,
    /// Seed (chart c fits with seed + c).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Where the rasteriser runs.
    #[arg(long, value_enum, default_value_t = Backend::Cpu)]
    backend: Backend,
    /// Resume from the checkpoint beside the output (the charts already finished).
    #[arg(long)]
    resume: bool,
    /// Output kernel (.safetensors).
    #[arg(short, long)]
    output: PathBuf,
}

/// Runs `gilo prt fit`.
pub fn fit(a: KernelFitArgs) -> Result<(), GiloError> {
    expect_extension(&a.output, "safetensors", "-o")?;
    let op = read_operator(&a.transport)?;
    let OperatorData::Exact(transport) = op.data else {
        return Err(GiloError::Format("this is a projection, not a transport".into()).in_file(&a.transport));
    };
    let (scene, name) = a.scene.load()?;
    scene.check_hash(&op.scene_hash).map_err(|e| e.in_file(&a.transport))?;
    let size = match (a.floats_per_vertex, a.target_rel_mse) {
        (Some(f), _) => KernelSize::FloatsPerVertex(f),
        (None, Some(e)) => KernelSize::TargetRelMse(e),
        (None, None) => unreachable!("clap requires one of the two"),
    };
    let options = KernelFitOptions { size, iterations: a.iters, seed: a.seed };
    options.check()?;
    let start = Instant::now();
    let atlas = ChartAtlas::new(&scene, a.atlas_res)?;
    let atlas_seconds = start.elapsed().as_secs_f64();
    tracing::info!(charts = atlas.charts.len(), atlas_res = a.atlas_res, "fitting one 4D kernel per chart");
    let stop = crate::fit::stop_flag();
    let checkpoint = gilo_fit::fit::checkpoint_path(&a.output).with_extension("safetensors");
    let bar = progress_bar(atlas.charts.len() as u64);
    bar.set_message("charts");
    let (outcome, fitted) = fit_kernel(
        &transport,
        &atlas,
        &options,
        a.backend,
        Some(Checkpointing { path: &checkpoint, resume: a.resume }),
        stop,
        &|done| bar.set_position(done as u64),
    )?;
    bar.finish_and_clear();
    let Some((kernels, fits)) = fitted.filter(|_| outcome == gilo_fit::fit::Outcome::Finished) else {
        eprintln!("gilo: interrupted; finished charts kept in {} (continue with --resume)", checkpoint.display());
        std::process::exit(130);
    };
    let seconds = start.elapsed().as_secs_f64();
    let chart_vertices: Vec<usize> = atlas.charts.iter().map(|c| c.vertices.len()).collect();
    let weight: usize = chart_vertices.iter().sum();
    let slice_rel_mse = fits.iter().zip(&chart_vertices).map(|(f, &v)| f.rel_l2 * f.rel_l2 * v as f64).sum::<f64>()
        / weight.max(1) as f64;
    // Each chart grows to its own target, so the target is met when every chart met it.
    let charts_missing_target = match size {
        KernelSize::TargetRelMse(e) => {
            let missed = fits.iter().filter(|f| f.rel_l2 > e.sqrt()).count();
            if missed > 0 {
                tracing::warn!(
                    target = e,
                    charts = missed,
                    "charts whose slices missed the relative MSE target (more --iters, or a looser target)"
                );
            }
            Some(missed)
        }
        KernelSize::FloatsPerVertex(_) => None,
    };
    let stats = json!({"seconds": seconds, "target_met": charts_missing_target.map(|m| m == 0),
                       "charts_missing_target": charts_missing_target, "atlas_seconds": atlas_seconds, "charts": atlas.charts.len(),
                       "lobes": kernels.mixture.len(), "slice_rel_mse": slice_rel_mse,
                       "worst_chart_rel_l2": fits.iter().map(|f| f.rel_l2).fold(0.0, f64::max),
                       "iterations_per_chart": a.iters, "size": format!("{size:?}"), "threads": rayon::current_num_threads()});
    let kernel = TransportKernel::new(kernels, &atlas, transport.res, &op.scene_hash, stats.clone())?;
    write_kernel(&a.output, &kernel)?;
    let _ = std::fs::remove_file(&checkpoint);
    println!(
        "{}",
        json!({"mesh": name, "transport": a.transport.display().to_string(), "output": a.output.display().to_string(),
               "floats_per_vertex": kernel.floats_per_vertex(), "stats": stats})
    );
    Ok(())
}

/// The kernel-only options of `gilo prt relight`.
#[derive(Args, Clone, Copy)]
pub struct KernelRelightArgs {
    /// With a kernel and an equirect map: the lobes of the environment fit made first (with
    /// `gilo prt env`'s other defaults).
    #[arg(long, default_value_t = 40)]
    env_gaussians: usize,
    #[command(flatten)]
    cull: CullArgs,
    /// With a kernel: the rasteriser's global relative L1 error budget for the lightmap splat.
    #[arg(long)]
    budget: Option<f64>,
    /// With a kernel: where the lightmap splat runs.
    #[arg(long, value_enum, default_value_t = Backend::Cpu)]
    backend: Backend,
}

/// The result of relighting through a kernel: per-vertex radiance, the lightmap when asked,
/// and what it measured.
pub struct KernelRelit {
    /// RGB per scene vertex.
    pub rgb: Vec<[f64; 3]>,
    /// The N×N lightmap and its atlas mesh, when one was asked for.
    pub lightmap: Option<(gilo_image::Image, gilo_scene::Mesh)>,
    /// Timings and culling statistics.
    pub stats: Value,
}

/// Relights `kernel_path` under the environment of `env` (a mixture, or a map fitted first).
pub fn relight(
    kernel_path: &Path,
    scene: &gilo_prt::PrtScene,
    env: &EnvArgs,
    options: KernelRelightArgs,
    lightmap: bool,
) -> Result<KernelRelit, GiloError> {
    let kernel = read_kernel(kernel_path)?;
    scene.check_hash(&kernel.scene_hash).map_err(|e| e.in_file(kernel_path))?;
    let start = Instant::now();
    let mixture = environment(env, options.env_gaussians)?;
    let env_seconds = start.elapsed().as_secs_f64();
    let policy = options.cull.policy()?;
    let start = Instant::now();
    let lit = kernel.apply(&mixture, &policy).map_err(|e| e.in_file(&env.env))?;
    let apply_seconds = start.elapsed().as_secs_f64();
    let start = Instant::now();
    let rgb = kernel.vertex_radiance(&lit).map_err(|e| e.in_file(kernel_path))?;
    let vertex_seconds = start.elapsed().as_secs_f64();
    let (image, splat_seconds) = if lightmap {
        let atlas = ChartAtlas::new(scene, kernel.atlas_res)?;
        let start = Instant::now();
        let image = kernel.splat_lightmap(&atlas, &lit, options.backend, options.budget)?;
        (Some((image, atlas.mesh)), Some(start.elapsed().as_secs_f64()))
    } else {
        (None, None)
    };
    let stats = json!({"env_seconds": env_seconds, "apply_seconds": apply_seconds, "vertex_seconds": vertex_seconds,
                       "splat_seconds": splat_seconds, "input_lobes": mixture.len(), "output_lobes": lit.lobes.len(),
                       "cull": lit.stats.to_json(&policy), "floats_per_vertex": kernel.floats_per_vertex(),
                       "atlas_res": kernel.atlas_res});
    Ok(KernelRelit { rgb, lightmap: image, stats })
}

/// The environment mixture: read, or fitted from a map with `gilo prt env`'s defaults.
fn environment(env: &EnvArgs, gaussians: usize) -> Result<Mixture, GiloError> {
    if gilo_core::io::Format::from_path(&env.env).is_ok() {
        if env.env_rotate != 0.0 {
            return Err(GiloError::InvalidArgument(
                "--env-rotate turns a map; a fitted mixture was turned when it was fitted".into(),
            )
            .in_file(&env.env));
        }
        return gilo_core::io::read_mixture(&env.env);
    }
    let image = env.read()?;
    let options = EnvFitOptions::new(gaussians);
    let bar = progress_bar((options.iterations + options.linear_iterations) as u64);
    bar.set_message("fitting the environment");
    let fit = fit_env(&image, env.env_rotate, &options, &mut |i| bar.set_position(i as u64))
        .map_err(|e| e.in_file(&env.env))?;
    bar.finish_and_clear();
    Ok(fit.mixture)
}
