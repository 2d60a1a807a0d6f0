//! `gilo prt transport|reference|project|relight|report|env|fit`: precomputed radiance transfer on
//! diffuse meshes (gilo-prt): the transport, the Monte Carlo ground truth, the baselines'
//! projections, relighting, a comparison page, and environment maps fitted as energy-true
//! mixtures over the octahedral square.

use crate::prt_kernel::{KernelFitArgs, KernelRelightArgs};
use crate::prt_report::{ReportArgs, report};
use clap::{Args, Subcommand};
use gilo_core::GiloError;
use gilo_core::io::Shard;
use gilo_core::io::read_mixture;
use gilo_image::Image;
use gilo_prt::csv::write_vertex_csv;
use gilo_prt::envfit::{EnvFitOptions, EnvTarget, finish_env_fit, refine_linear};
use gilo_prt::envsample::EnvSampler;
use gilo_prt::kernel::is_kernel_file;
use gilo_prt::lightmap::bake_lightmap;
use gilo_prt::operator::{
    FitOptions, PreparedEnv, prepare_env, prepare_env_mixture, project, read_operator, relight, write_operator,
};
use gilo_prt::reference::reference_radiance;
use gilo_prt::scene::{DEFAULT_GROUND_RES, parse_albedo};
use gilo_prt::transport::{compute_transport, direct_vertices};
use gilo_prt::{Method, PrtScene, SceneOptions, TransportOptions};
use gilo_raster::render::Backend;
use gilo_scene::obj_write::write_obj;
use indicatif::{ProgressBar, ProgressStyle};
use serde_json::json;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The `gilo prt` subcommands.
#[derive(Subcommand)]
pub enum PrtCommand {
    /// Per-vertex light transport over the R×R equal-area octahedral texels (direct and
    /// interreflected), as a shardable reference file.
    Transport(TransportArgs),
    /// The ground truth: per-vertex Monte Carlo exit radiance under the full-resolution map
    /// (luminance importance sampling + cosine sampling, MIS), with its standard error.
    Reference(ReferenceArgs),
    /// Precomputes a method's coefficients from a transport: exact, sh:n, haar:K, gauss2d:K.
    Project(ProjectArgs),
    /// Relights with an operator file (a transport or a projection) under an environment map or
    /// a fitted environment mixture (`gilo prt env`); times the relighting apart from the I/O.
    Relight(RelightArgs),
    /// An HTML page comparing the reference with every method: renders, error images, and a
    /// table of floats per vertex, MSE, relative MSE and times.
    Report(ReportArgs),
    /// Fits an equirect map as N 2D Gaussians over the equal-area octahedral square (radiance,
    /// RGB), with each channel's energy 4π∫∫g kept and the brightest direction within a texel.
    Env(EnvFitArgs),
    /// Fits the 4D transport kernel K(u, v, s, t) of each lightmap chart from direction slices
    /// (lightmaps interpolated from the vertex transports) and vertex slices (the transports).
    Fit(KernelFitArgs),
}

/// `gilo prt env`.
#[derive(Args)]
pub struct EnvFitArgs {
    /// Equirectangular environment map (.exr or .hdr; RGB or RGBA).
    map: PathBuf,
    /// Degrees added to φ of the map (a turn about +y).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    env_rotate: f64,
    /// Lobes N (the paper uses 3, 20, 40 and 100).
    #[arg(long)]
    gaussians: usize,
    /// Octahedral fit grid R (R×R texels).
    #[arg(long, default_value_t = gilo_prt::envfit::DEFAULT_RES)]
    res: usize,
    /// Fitter iterations under the tone-mapped loss.
    #[arg(long, default_value_t = gilo_prt::envfit::DEFAULT_ITERATIONS)]
    iters: usize,
    /// Further iterations under the linear L2 loss (lobes move to where the energy is).
    #[arg(long, default_value_t = gilo_prt::envfit::DEFAULT_LINEAR_ITERATIONS)]
    linear_iters: usize,
    /// Seed of every random choice.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Where the rasteriser runs.
    #[arg(long, value_enum, default_value_t = Backend::default())]
    backend: Backend,
    /// Resume from the checkpoint beside the output.
    #[arg(long)]
    resume: bool,
    /// Output mixture (.json or .safetensors).
    #[arg(short, long)]
    output: PathBuf,
}

/// The scene: a mesh file or a built-in scene, with its ground and albedo.
#[derive(Args, Clone)]
pub struct SceneArgs {
    /// Mesh (.obj, .obj.zst, .gltf, .glb).
    #[arg(long, required_unless_present = "scene", conflicts_with = "scene")]
    pub mesh: Option<PathBuf>,
    /// A built-in scene instead of a mesh: `plane-occluders` (a plane under three small boxes).
    #[arg(long)]
    pub scene: Option<String>,
    /// Adds a receiving ground plane under the mesh (contact shadows).
    #[arg(long)]
    pub ground: bool,
    /// Ground quads per side (the ground's per-vertex resolution), and the built-in plane's.
    #[arg(long, default_value_t = DEFAULT_GROUND_RES)]
    pub ground_res: u32,
    /// Albedo A or R,G,B for every vertex, overriding the file's materials [default: the file's,
    /// else 0.8].
    #[arg(long)]
    pub albedo: Option<String>,
    /// Accepts edges shared by more than two triangles (interiors built as triangle soups).
    #[arg(long)]
    pub allow_non_manifold: bool,
}

impl SceneArgs {
    /// Builds the scene; errors name the file.
    pub fn load(&self) -> Result<(PrtScene, String), GiloError> {
        let albedo = self.albedo.as_deref().map(parse_albedo).transpose()?;
        match (&self.mesh, self.scene.as_deref()) {
            (Some(path), _) => {
                let options = SceneOptions {
                    ground: self.ground.then_some(self.ground_res),
                    albedo,
                    allow_non_manifold: self.allow_non_manifold,
                };
                Ok((PrtScene::read(path, options)?, path.display().to_string()))
            }
            (None, Some("plane-occluders")) => {
                Ok((PrtScene::plane_occluders(self.ground_res, albedo)?, "plane-occluders".into()))
            }
            (None, other) => Err(GiloError::InvalidArgument(format!(
                "--scene {other:?}: the built-in scene is plane-occluders (or give --mesh)"
            ))),
        }
    }

    fn ground(&self) -> Option<u32> {
        (self.ground || self.scene.is_some()).then_some(self.ground_res)
    }
}

/// `gilo prt transport`.
#[derive(Args)]
pub struct TransportArgs {
    #[command(flatten)]
    scene: SceneArgs,
    /// Octahedral resolution R (R×R texels per vertex).
    #[arg(long, default_value_t = 32)]
    oct_res: usize,
    /// Interreflection passes B.
    #[arg(long, default_value_t = 0)]
    bounces: u32,
    /// Stratified directions per texel S.
    #[arg(long, default_value_t = 4)]
    spp: u32,
    /// Cosine-distributed directions per vertex and bounce pass.
    #[arg(long, default_value_t = 64)]
    bounce_rays: u32,
    /// Seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Computes only part K/N (merge the parts with `gilo reference merge`).
    #[arg(long)]
    shard: Option<Shard>,
    /// Output transport (.safetensors).
    #[arg(short, long)]
    output: PathBuf,
}

/// `gilo prt reference`.
#[derive(Args)]
pub struct ReferenceArgs {
    #[command(flatten)]
    scene: SceneArgs,
    #[command(flatten)]
    env: EnvArgs,
    /// Interreflection passes.
    #[arg(long, default_value_t = 0)]
    bounces: u32,
    /// Sample pairs (environment + cosine) per vertex, and cosine samples per bounce pass.
    #[arg(long, default_value_t = 256)]
    spp: u32,
    /// Seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Also writes the per-vertex standard errors, as a CSV of the same layout.
    #[arg(long)]
    std_error: Option<PathBuf>,
    #[command(flatten)]
    lightmap: LightmapArgs,
    /// Output per-vertex CSV (x,y,z,nx,ny,nz,r,g,b).
    #[arg(short, long)]
    output: PathBuf,
}

/// An environment map and its rotation.
#[derive(Args, Clone)]
pub struct EnvArgs {
    /// Equirectangular environment map (.exr or .hdr; RGB or RGBA); `gilo prt relight` also takes
    /// a fitted mixture (.json or .safetensors, from `gilo prt env`).
    #[arg(long)]
    pub env: PathBuf,
    /// Degrees added to φ of the map (a turn about +y).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub env_rotate: f64,
}

impl EnvArgs {
    /// Reads the map; errors name the file.
    pub fn read(&self) -> Result<Image, GiloError> {
        let image = Image::read(&self.env)?;
        gilo_prt::envsample::check_env_image(&image).map_err(|e| e.in_file(&self.env))?;
        Ok(image)
    }
}

/// An optional lightmap output.
#[derive(Args, Clone)]
pub struct LightmapArgs {
    /// Also bakes the result into an N×N lightmap (.exr), with the atlas mesh beside it (.obj)
    /// for `gilo scene render`.
    #[arg(long)]
    lightmap: Option<PathBuf>,
    /// Lightmap resolution N [default: 512; with a kernel, the kernel's atlas resolution, which
    /// N must then equal].
    #[arg(long)]
    res: Option<u32>,
}

/// The lightmap resolution of a per-vertex result.
const DEFAULT_LIGHTMAP_RES: u32 = 512;

/// `gilo prt project`.
#[derive(Args)]
pub struct ProjectArgs {
    /// Transport file (from `gilo prt transport`).
    transport: PathBuf,
    /// exact, sh:n (n² coefficients), haar:K (K largest Haar coefficients), gauss2d:K.
    #[arg(long)]
    method: Method,
    /// Adam iterations per vertex of the gauss2d fit.
    #[arg(long, default_value_t = 300)]
    iterations: usize,
    /// Seed of the gauss2d fit.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Output operator (.safetensors).
    #[arg(short, long)]
    output: PathBuf,
}

/// `gilo prt relight`.
#[derive(Args)]
pub struct RelightArgs {
    /// Operator file: a transport (method exact), a projection, or a 4D kernel (`gilo prt fit`).
    #[arg(long)]
    operator: PathBuf,
    #[command(flatten)]
    kernel: KernelRelightArgs,
    #[command(flatten)]
    scene: SceneArgs,
    #[command(flatten)]
    env: EnvArgs,
    #[command(flatten)]
    lightmap: LightmapArgs,
    /// Output per-vertex CSV (x,y,z,nx,ny,nz,r,g,b).
    #[arg(short, long)]
    output: PathBuf,
}

/// Runs a `gilo prt` subcommand.
pub fn run(cmd: PrtCommand) -> Result<(), GiloError> {
    match cmd {
        PrtCommand::Transport(a) => transport(a),
        PrtCommand::Reference(a) => reference(a),
        PrtCommand::Project(a) => project_cmd(a),
        PrtCommand::Relight(a) => relight_cmd(a),
        PrtCommand::Report(a) => report(a),
        PrtCommand::Env(a) => env_fit(a),
        PrtCommand::Fit(a) => crate::prt_kernel::fit(a),
    }
}

/// Checks that `path` ends in `.ext`.
pub fn expect_extension(path: &Path, ext: &str, flag: &str) -> Result<(), GiloError> {
    if path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() != Some(ext) {
        return Err(GiloError::InvalidArgument(format!("{flag} {}: the file must end in .{ext}", path.display())));
    }
    Ok(())
}

/// A progress bar over `total` steps.
pub fn progress_bar(total: u64) -> ProgressBar {
    let bar = ProgressBar::new(total);
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} [{elapsed_precise}<{eta_precise}] {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar
}

fn transport(a: TransportArgs) -> Result<(), GiloError> {
    expect_extension(&a.output, "safetensors", "-o")?;
    let opts =
        TransportOptions { res: a.oct_res, bounces: a.bounces, spp: a.spp, bounce_rays: a.bounce_rays, seed: a.seed };
    opts.check()?;
    let (scene, name) = a.scene.load()?;
    let shard = a.shard.unwrap_or(Shard::WHOLE);
    let units: Vec<usize> = shard.units(scene.vertices()).collect();
    let own = scene.own_vertices();
    let work = direct_vertices(&scene, &units, &own, a.bounces).len() + a.bounces as usize * own.len();
    let bar = progress_bar(work as u64);
    bar.set_message("vertex passes");
    let start = Instant::now();
    let albedo = a.scene.albedo.as_deref().map(parse_albedo).transpose()?;
    let run = compute_transport(&scene, &opts, shard, &name, a.scene.ground(), albedo, &|n| bar.inc(n))?;
    let seconds = start.elapsed().as_secs_f64();
    bar.finish_and_clear();
    run.set.write(&a.output)?;
    tracing::info!(seconds, rays = run.rays, output = %a.output.display(), "transport written");
    println!(
        "{}",
        json!({"mesh": name, "output": a.output.display().to_string(), "vertices": scene.vertices(),
               "computed_vertices": own.len(), "channels": scene.channels(), "oct_res": a.oct_res,
               "bounces": a.bounces, "spp": a.spp, "bounce_rays": a.bounce_rays, "shard": a.shard.map(|s| s.to_string()),
               "rays": run.rays, "seconds": seconds, "rays_per_second": run.rays as f64 / seconds.max(1e-12),
               "threads": rayon::current_num_threads(), "scene_hash": scene.hash_hex()})
    );
    Ok(())
}

/// Writes the per-vertex result as CSV, and the lightmap with its atlas mesh if asked.
fn write_outputs(
    scene: &PrtScene,
    rgb: &[[f64; 3]],
    output: &Path,
    lightmap: &LightmapArgs,
) -> Result<Option<PathBuf>, GiloError> {
    let Some(path) = &lightmap.lightmap else {
        write_vertex_csv(output, scene.mesh(), rgb)?;
        return Ok(None);
    };
    let (image, atlas) = bake_lightmap(scene, rgb, lightmap.res.unwrap_or(DEFAULT_LIGHTMAP_RES))?;
    let obj = path.with_extension("obj");
    write_vertex_csv(output, scene.mesh(), rgb)?;
    image.write(path)?;
    write_obj(&atlas, &obj)?;
    Ok(Some(obj))
}

/// Checks the names of a per-vertex CSV output and its optional lightmap.
fn check_outputs(output: &Path, lightmap: &LightmapArgs) -> Result<(), GiloError> {
    expect_extension(output, "csv", "-o")?;
    lightmap.lightmap.as_deref().map_or(Ok(()), |p| expect_extension(p, "exr", "--lightmap"))
}

fn reference(a: ReferenceArgs) -> Result<(), GiloError> {
    check_outputs(&a.output, &a.lightmap)?;
    let (scene, name) = a.scene.load()?;
    let image = a.env.read()?;
    let env = EnvSampler::new(&image, a.env.env_rotate).map_err(|e| e.in_file(&a.env.env))?;
    let bar = progress_bar(((1 + a.bounces) as usize * scene.own_vertices().len()) as u64);
    let start = Instant::now();
    let r = reference_radiance(&scene, &env, a.spp, a.bounces, a.seed, &|n| bar.inc(n))?;
    let seconds = start.elapsed().as_secs_f64();
    bar.finish_and_clear();
    if let Some(path) = &a.std_error {
        write_vertex_csv(path, scene.mesh(), &r.std_error)?;
    }
    let atlas = write_outputs(&scene, &r.radiance, &a.output, &a.lightmap)?;
    let mean_rel_error = r
        .radiance
        .iter()
        .zip(&r.std_error)
        .map(|(b, e)| (0..3).map(|c| e[c] / b[c].max(1e-12)).sum::<f64>() / 3.0)
        .sum::<f64>()
        / r.radiance.len().max(1) as f64;
    println!(
        "{}",
        json!({"mesh": name, "env": a.env.env.display().to_string(), "env_rotate": a.env.env_rotate,
               "output": a.output.display().to_string(), "vertices": scene.vertices(), "spp": a.spp,
               "bounces": a.bounces, "rays": r.rays, "seconds": seconds,
               "rays_per_second": r.rays as f64 / seconds.max(1e-12),
               "env_peak_to_mean": env.peak_to_mean(), "noise_rel_mse": r.noise_rel_mse(), "mean_relative_std_error": mean_rel_error,
               "atlas": atlas.map(|p| p.display().to_string())})
    );
    Ok(())
}

fn project_cmd(a: ProjectArgs) -> Result<(), GiloError> {
    expect_extension(&a.output, "safetensors", "-o")?;
    let op = read_operator(&a.transport)?;
    let gilo_prt::operator::OperatorData::Exact(transport) = op.data else {
        return Err(GiloError::Format("this is a projection, not a transport".into()).in_file(&a.transport));
    };
    if let Method::Haar(_) = a.method {
        gilo_prt::haar::check_res(transport.res).map_err(|e| e.in_file(&a.transport))?;
    }
    let bar = progress_bar(transport.vertices as u64);
    let start = Instant::now();
    let fit = FitOptions { iterations: a.iterations, seed: a.seed };
    let (res, channels) = (transport.res, transport.channels);
    let projected = project(transport, op.provenance.clone(), a.method, fit, &|n| bar.inc(n))
        .map_err(|e| e.in_file(&a.transport))?;
    let seconds = start.elapsed().as_secs_f64();
    bar.finish_and_clear();
    let mut projected = projected;
    projected.stats["seconds"] = json!(seconds);
    match a.method {
        Method::Exact => {
            // The exact operator is the transport file itself, copied atomically.
            let bytes = std::fs::read(&a.transport).map_err(|e| GiloError::Io(e).in_file(&a.transport))?;
            gilo_core::io::write_atomically(&a.output, &bytes)?
        }
        _ => write_operator(&projected, &a.output)?,
    }
    println!(
        "{}",
        json!({"transport": a.transport.display().to_string(), "method": a.method.to_string(),
               "output": a.output.display().to_string(), "vertices": projected.vertices,
               "floats_per_vertex": a.method.floats_per_vertex(res, channels), "seconds": seconds,
               "stats": projected.stats})
    );
    Ok(())
}

fn relight_cmd(a: RelightArgs) -> Result<(), GiloError> {
    check_outputs(&a.output, &a.lightmap)?;
    let (scene, name) = a.scene.load()?;
    if is_kernel_file(&a.operator) {
        return relight_kernel_cmd(&a, &scene, &name);
    }
    // A fitted environment mixture (`gilo prt env`) or a map.
    let mixture = gilo_core::io::Format::from_path(&a.env.env).is_ok();
    if mixture && a.env.env_rotate != 0.0 {
        return Err(GiloError::InvalidArgument(
            "--env-rotate turns a map; a fitted mixture was turned when it was fitted (gilo prt env --env-rotate)"
                .into(),
        )
        .in_file(&a.env.env));
    }
    let env = if mixture { EnvSource::Mixture(read_mixture(&a.env.env)?) } else { EnvSource::Map(a.env.read()?) };
    let op = read_operator(&a.operator)?;
    scene.check_hash(&op.scene_hash).map_err(|e| e.in_file(&a.operator))?;
    let (rgb, env_seconds, relight_seconds) = match &env {
        EnvSource::Map(image) => timed_relight(&op, || prepare_env(&op, image, a.env.env_rotate))?,
        EnvSource::Mixture(m) => timed_relight(&op, || prepare_env_mixture(&op, m).map_err(|e| e.in_file(&a.env.env)))?,
    };
    let atlas = write_outputs(&scene, &rgb, &a.output, &a.lightmap)?;
    println!(
        "{}",
        json!({"operator": a.operator.display().to_string(), "method": op.method().to_string(), "mesh": name,
               "env": a.env.env.display().to_string(), "env_rotate": a.env.env_rotate,
               "output": a.output.display().to_string(), "vertices": op.vertices,
               "floats_per_vertex": op.method().floats_per_vertex(op.res, op.channels),
               "env_seconds": env_seconds, "relight_seconds": relight_seconds,
               "atlas": atlas.map(|p| p.display().to_string())})
    );
    Ok(())
}

/// `gilo prt relight` through a 4D kernel: closed-form apply, per-vertex lookups, and the
/// lightmap in one masked splat at the kernel's atlas resolution.
fn relight_kernel_cmd(a: &RelightArgs, scene: &PrtScene, name: &str) -> Result<(), GiloError> {
    let relit = crate::prt_kernel::relight(&a.operator, scene, &a.env, a.kernel, a.lightmap.lightmap.is_some())?;
    let atlas = match (&a.lightmap.lightmap, relit.lightmap) {
        (Some(path), Some((image, mesh))) => {
            if a.lightmap.res.is_some_and(|n| n != image.width) {
                return Err(GiloError::InvalidArgument(format!(
                    "--res: a kernel's lightmap is at its atlas resolution {}",
                    image.width
                ))
                .in_file(&a.operator));
            }
            let obj = path.with_extension("obj");
            write_vertex_csv(&a.output, scene.mesh(), &relit.rgb)?;
            image.write(path)?;
            write_obj(&mesh, &obj)?;
            Some(obj)
        }
        _ => {
            write_vertex_csv(&a.output, scene.mesh(), &relit.rgb)?;
            None
        }
    };
    println!(
        "{}",
        json!({"operator": a.operator.display().to_string(), "method": "kernel", "mesh": name,
               "env": a.env.env.display().to_string(), "output": a.output.display().to_string(),
               "vertices": relit.rgb.len(), "stats": relit.stats, "atlas": atlas.map(|p| p.display().to_string())})
    );
    Ok(())
}

/// The environment of `gilo prt relight`: an equirect map or a fitted mixture.
enum EnvSource {
    Map(Image),
    Mixture(gilo_core::Mixture),
}

/// Relights `op` under the environment that `prepare` makes: the radiance, the seconds preparing
/// the environment (SH projection, octahedral resampling, Haar transform), and the seconds of
/// the per-vertex products (the median of 5 runs).
pub fn timed_relight(
    op: &gilo_prt::Operator,
    prepare: impl FnOnce() -> Result<PreparedEnv, GiloError>,
) -> Result<(Vec<[f64; 3]>, f64, f64), GiloError> {
    let start = Instant::now();
    let env = prepare()?;
    let env_seconds = start.elapsed().as_secs_f64();
    let mut rgb = Vec::new();
    let mut times = Vec::new();
    for _ in 0..5 {
        let start = Instant::now();
        rgb = relight(op, &env)?;
        times.push(start.elapsed().as_secs_f64());
    }
    times.sort_by(f64::total_cmp);
    Ok((rgb, env_seconds, times[2]))
}

fn env_fit(a: EnvFitArgs) -> Result<(), GiloError> {
    gilo_core::io::Format::from_path(&a.output)?;
    let options = EnvFitOptions {
        gaussians: a.gaussians,
        res: a.res,
        iterations: a.iters,
        linear_iterations: a.linear_iters,
        seed: a.seed,
    };
    let image = EnvArgs { env: a.map.clone(), env_rotate: a.env_rotate }.read()?;
    let target = EnvTarget::new(&image, a.env_rotate, a.res).map_err(|e| e.in_file(&a.map))?;
    tracing::info!(map = %a.map.display(), res = a.res, gaussians = a.gaussians, "fitting the environment");
    let mut config = options.config();
    config.checkpoint_every = 200;
    let (fitter, seconds) = crate::fit::run_with_checkpoints(&target.slicer, &config, a.backend, &a.output, a.resume)?;
    let start = Instant::now();
    let bar = progress_bar(a.linear_iters as u64);
    bar.set_message("linear refinement");
    let refined =
        refine_linear(&target, &fitter.mixture()?, &options, &mut |i| bar.set_position((i - a.iters) as u64))?;
    bar.finish_and_clear();
    let fit = finish_env_fit(&target, &refined)?;
    let seconds = seconds + start.elapsed().as_secs_f64();
    tracing::info!(lobes = fit.stats.lobes, rel_l2 = fit.stats.rel_l2, "solved the weights in linear radiance");
    let mut mixture = fit.mixture.clone();
    mixture
        .meta
        .insert("provenance".into(), fit.provenance(&a.map.display().to_string(), a.env_rotate, &options, seconds));
    gilo_core::io::write_mixture(&a.output, &mixture)?;
    let _ = std::fs::remove_file(gilo_fit::fit::checkpoint_path(&a.output));
    println!("{}", json!({"stats": fit.stats, "seconds": seconds}));
    Ok(())
}
