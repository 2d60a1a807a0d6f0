//! `gilo poisson ...`: precomputed Poisson kernels for 2D Dirichlet problems (the paper's §5.1).

use crate::args::parse_size;
use clap::{Args, Subcommand};
use gilo_core::io::Shard;
use gilo_core::io::{read_mixture, write_mixture};
use gilo_core::{CullPolicy, GiloError};
use gilo_fit::fit::{Budget, FitConfig, Fitter, Objective, Outcome, checkpoint_path};
use gilo_image::Filter;
use gilo_poisson::boundary::{SpanValues, read_boundary};
use gilo_poisson::harmonic::{self, CHECK_INSET, CHECK_SAMPLES, Harmonic};
use gilo_poisson::kernel::{DISK_RECIPE, finish_kernel, fit_config, kernel_domain, kernel_slicer};
use gilo_poisson::reference::{ReferenceSpec, SpanBins, default_z_bins, harmonic_measure_part};
use gilo_poisson::solve::{DEFAULT_BUDGET, SolveMethod, SolveSettings, Solver};
use gilo_poisson::target::{UnseenTarget, fit_to_unseen_target, slice_target, unseen_rel_l2};
use gilo_poisson::wos::WosOptions;
use gilo_poisson::{Domain, ReferenceVolume, wos};
use gilo_raster::Backend;
use gilo_report::write_json;
use serde_json::json;
use std::path::{Path, PathBuf};

/// The `gilo poisson` subcommands.
#[derive(Subcommand)]
pub enum PoissonCommand {
    /// Walk-on-Spheres harmonic measure per pixel: every slice P(·, ·, z) in one run.
    Reference(ReferenceArgs),
    /// Fits the 3D kernel P(x, y, z) to a reference through its slices at z.
    Fit(FitArgs),
    /// Solves for boundary values with the fitted kernel, in closed form, and splats u.
    Solve(SolveArgs),
    /// The Monte Carlo baseline: Walk on Spheres for the given boundary values.
    Wos(WosArgs),
    /// The inverse problem: boundary values whose solve matches a target u (kernel fixed).
    Inverse(InverseArgs),
    /// Checks a kernel against exact solutions: harmonic functions of the plane, whose boundary
    /// values make them the solution on any domain (no Monte Carlo noise).
    Check(CheckArgs),
    /// The whole pipeline on `disk`, `star`, `occluder`, `open-curve` and `octopus`: accuracy
    /// against WoS at 128² and 256², exact harmonic solutions, culling and budget, timings,
    /// baselines → report.html.
    Demo(crate::poisson_demo::PoissonDemoArgs),
}

/// `gilo poisson inverse`.
#[derive(Args)]
pub struct InverseArgs {
    /// Fitted kernel.
    #[arg(long)]
    kernel: PathBuf,
    /// Target solution (EXR, 1 channel, over the domain's bounding box).
    #[arg(long)]
    target: PathBuf,
    /// Lobes of the boundary mixture (spread evenly over z, width 1/lobes, weights by least
    /// squares).
    #[arg(long, default_value_t = 64)]
    lobes: usize,
    /// Adam iterations refining means, widths and weights after the least-squares start (the
    /// best parameters seen are kept).
    #[arg(long, default_value_t = 0)]
    iters: usize,
    /// Output boundary mixture (.json or .safetensors).
    #[arg(short, long)]
    output: PathBuf,
}

/// `gilo poisson reference`.
#[derive(Args)]
pub struct ReferenceArgs {
    /// Built-in domain (disk, square, occluder, open-curve, star, octopus) or a domain JSON file.
    #[arg(long)]
    domain: String,
    /// Pixels per side of the reference grid over the domain's bounding box. The defaults of
    /// --res, --z-bins (128 for the disk) and --walks are the recipe of the shipped disk kernel (about 110M walks,
    /// some 5 minutes on 2 cores): fewer bins or walks leave narrow boundary values worse.
    #[arg(long, default_value_t = DISK_RECIPE.res)]
    res: u32,
    /// z bins (a power of two suits the Haar baseline). Default: the smallest power of two, at
    /// least 128, whose bins span at most the domain's mean half-thickness A/L of boundary arc
    /// (B ≥ L²/A), and at most one bin per pixel of arc: 128 for the disk, occluder and
    /// open-curve, 256 for the star's thin arms; raised (past the pixel cap) until every curve's
    /// span holds two bins, so a small hole keeps slices of its own (see
    /// `gilo_poisson::reference::default_z_bins`). A count that leaves a curve no bin is an error.
    #[arg(long)]
    z_bins: Option<usize>,
    /// Walks per pixel.
    #[arg(long, default_value_t = DISK_RECIPE.walks)]
    walks: u32,
    /// What a pixel holds: `pixel`, its average (walks start uniformly over the pixel box, and
    /// the fit uses the pixel filter), or `point`, the value at its centre.
    #[arg(long, value_enum, default_value_t = Filter::Pixel)]
    footprint: Filter,
    /// Seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Compute and write only part K of N (pixels p with p mod N = K); `gilo reference merge`
    /// joins the N parts into the file an unsharded run writes.
    #[arg(long, value_name = "K/N")]
    shard: Option<Shard>,
    /// Output reference file (.safetensors).
    #[arg(short, long)]
    output: PathBuf,
}

/// `gilo poisson fit`.
#[derive(Args)]
pub struct FitArgs {
    /// The domain the reference was computed for.
    #[arg(long)]
    domain: String,
    /// Reference file from `gilo poisson reference`.
    #[arg(long)]
    reference: PathBuf,
    /// Lobe budget (the paper uses 1200–3000).
    #[arg(long, conflicts_with = "target_rel_l2", required_unless_present = "target_rel_l2")]
    gaussians: Option<usize>,
    /// Grow the kernel until it meets this relative L2 error E on boundary values it never saw:
    /// the largest interior error of its solves of exact harmonic solutions (x² − y²,
    /// Re (x+iy)³, eˣ cos y; printed as `unseen_rel_l2`). Round 1 grows lobes until the error
    /// against the slices reaches √(E² + n²), n being the reference's Monte Carlo noise. While
    /// the unseen error misses E, each further round continues from the last kernel, aiming at
    /// the kernel's own share √(s² − n²) of the slice error s times E/unseen (10–50% lower).
    /// The rounds stop when E is met; when the next round would aim below n, the noise floor (a
    /// reference with more walks is needed); at --max-gaussians; or at --max-rounds. The kernel
    /// with the lowest unseen error is written and the exit code is 0; `target_met` and
    /// `stopped_because` in the summary (and a warning) say whether E was met and why not.
    #[arg(long)]
    target_rel_l2: Option<f64>,
    /// Lobe cap for --target-rel-l2.
    #[arg(long, default_value_t = 3000)]
    max_gaussians: usize,
    /// Round cap for --target-rel-l2 (round 1 included).
    #[arg(long, default_value_t = 4)]
    max_rounds: usize,
    /// Iterations, each a batch of one slice per 16 reference z bins, at least 8 (so every bin is
    /// drawn about 250 times in 4000); with --target-rel-l2, the cap of each round.
    #[arg(long, default_value_t = DISK_RECIPE.iterations)]
    iters: usize,
    /// Seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// The data term: `l1-dssim` (the shipped kernels' recipe) or `l2` (unbiased on the
    /// reference's Monte Carlo counts, so the rim keeps its mass; converges slower).
    #[arg(long, value_enum, default_value_t = Objective::L1DSsim)]
    objective: Objective,
    /// Where the rasteriser runs.
    #[arg(long, value_enum, default_value_t = Backend::default())]
    backend: Backend,
    /// Output kernel (.json or .safetensors); the checkpoint sits beside it.
    #[arg(short, long)]
    output: PathBuf,
    /// Resume from the checkpoint beside the output (after Ctrl-C, which leaves one). With
    /// --target-rel-l2 the checkpoint holds round 1; later rounds rerun from its end.
    #[arg(long)]
    resume: bool,
    /// Checkpoint every this many iterations.
    #[arg(long, default_value_t = 200)]
    checkpoint_every: usize,
}

/// The solve's two corrections of the kernel's image, shared by `solve` and `check`.
#[derive(Args, Clone, Copy)]
pub struct Corrections {
    /// Leave u unnormalised: skip the division by the kernel's unit response K[1] that makes
    /// constants exact (see `gilo_poisson::solve::Solver`).
    #[arg(long)]
    no_normalise: bool,
    /// Leave the boundary layer as the kernel gives it: skip the interpolation along the normal
    /// within a reference pixel of the boundary (see `gilo_poisson::layer`).
    #[arg(long)]
    no_boundary_layer: bool,
}

/// `gilo poisson solve`.
#[derive(Args)]
pub struct SolveArgs {
    /// Fitted kernel.
    #[arg(long)]
    kernel: PathBuf,
    /// Boundary values: a 1D mixture over z (.json/.safetensors) or `z,value` samples (.csv).
    #[arg(long)]
    boundary: PathBuf,
    /// Output size WxH over the domain's bounding box.
    #[arg(long, default_value = "256x256")]
    size: String,
    /// How K[g] is evaluated: `conditional` splats each kernel lobe once, its z-conditional read
    /// from a table of the blurred boundary values (no pairs, so nothing culled; the CPU only),
    /// `pairs` forms and splats the culled output lobes (the paper's, on any backend), `auto`
    /// picks, when the splat runs on the CPU, `conditional` for boundary values of at least 32
    /// lobes and the cheaper of the two by a cost model below that
    /// (`gilo_poisson::conditional::SplatWork`); `pairs` on a GPU.
    #[arg(long, value_enum, default_value_t = SolveMethod::default())]
    method: SolveMethod,
    /// Drop pairs of exact mass ≤ EPS (bound recorded in the summary; pairs only).
    #[arg(long, allow_hyphen_values = true)]
    cull_mass: Option<f64>,
    /// The paper's K-σ overlap test (pairs only).
    #[arg(long, allow_hyphen_values = true)]
    cull_sigma: Option<f64>,
    /// The rasteriser's global error budget ε: ∫|K[g] − K_ε[g]| ≤ ε Σ|w| over the output lobes
    /// (before the division by the unit response), with light, wide lobes cut hard or dropped
    /// (0 keeps every footprint whole; pairs only).
    #[arg(long, default_value_t = DEFAULT_BUDGET, allow_hyphen_values = true)]
    budget: f64,
    #[command(flatten)]
    corrections: Corrections,
    /// Where the rasteriser runs.
    #[arg(long, value_enum, default_value_t = Backend::default())]
    backend: Backend,
    /// Output image (.exr linear; a colour-mapped .png preview is written beside it).
    #[arg(short, long)]
    output: PathBuf,
}

/// `gilo poisson check`.
#[derive(Args)]
pub struct CheckArgs {
    /// Fitted kernel.
    #[arg(long)]
    kernel: PathBuf,
    /// Output sizes WxH over the domain's bounding box (comma-separated).
    #[arg(long, default_value = "128x128,256x256")]
    sizes: String,
    /// Boundary samples `z = (k + ½)/n` of each function (fitted as a CSV is).
    #[arg(long, default_value_t = CHECK_SAMPLES)]
    samples: usize,
    /// Where the rasteriser runs.
    #[arg(long, value_enum, default_value_t = Backend::default())]
    backend: Backend,
    /// Also report the errors over the pixels farther than this (in domain units) from the
    /// boundary, and the mean signed error within it (`rim_bias`).
    #[arg(long, default_value_t = CHECK_INSET)]
    inset: f64,
    /// Also write each case's error image `|u − f|` (EXR with a PNG preview) into this folder.
    #[arg(long)]
    out: Option<PathBuf>,
    #[command(flatten)]
    corrections: Corrections,
}

/// `gilo poisson check`: one JSON line per harmonic function and size, with the relative L2 and
/// the worst pixel (relative to the largest |f|), over the interior and beyond the inset.
fn check(a: CheckArgs) -> Result<(), GiloError> {
    let kernel = read_mixture(&a.kernel)?;
    let domain = kernel_domain(&kernel).map_err(|e| e.in_file(&a.kernel))?;
    let sizes: Vec<(u32, u32)> = a.sizes.split(',').map(parse_size).collect::<Result<_, _>>()?;
    let settings = SolveSettings {
        normalise: !a.corrections.no_normalise,
        boundary_layer: !a.corrections.no_boundary_layer,
        ..SolveSettings::exact(a.backend)
    };
    // f ≡ 1 is exact by construction once normalised, so it checks the kernel's own unit response.
    let raw = SolveSettings { normalise: false, boundary_layer: false, ..settings };
    let solvers = sizes
        .iter()
        .map(|&size| Ok((Solver::new(&kernel, &domain, size, &settings)?, Solver::new(&kernel, &domain, size, &raw)?)))
        .collect::<Result<Vec<_>, GiloError>>()?;
    for (k, f) in Harmonic::on(&domain).into_iter().enumerate() {
        for ((w, h), (normalised, unnormalised)) in sizes.iter().copied().zip(&solvers) {
            let solver = if f == Harmonic::One { unnormalised } else { normalised };
            let c = harmonic::check(solver, f, a.samples, a.inset)?;
            if let Some(dir) = &a.out {
                std::fs::create_dir_all(dir).map_err(|e| GiloError::Io(e).in_file(dir))?;
                write_with_preview(&c.error, &dir.join(format!("error_{k}_{w}x{h}.exr")))?;
            }
            println!(
                "{}",
                json!({"function": f.name(), "size": format!("{w}x{h}"), "normalised": solver.settings().normalise,
                       "rel_l2": c.all.rel_l2, "worst_pixel": c.all.worst,
                       "inset_rel_l2": c.inset.rel_l2, "inset_worst_pixel": c.inset.worst, "rim_bias": c.rim_bias})
            );
        }
    }
    Ok(())
}

/// `gilo poisson wos`.
#[derive(Args)]
pub struct WosArgs {
    /// Domain.
    #[arg(long)]
    domain: String,
    /// Boundary values (as for solve).
    #[arg(long)]
    boundary: PathBuf,
    /// Output size WxH.
    #[arg(long, default_value = "256x256")]
    size: String,
    /// Walks per pixel.
    #[arg(long, default_value_t = 256)]
    walks: u32,
    /// Seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Output image (.exr; a .png preview is written beside it).
    #[arg(short, long)]
    output: PathBuf,
}

fn write_with_preview(image: &gilo_image::Image, output: &Path) -> Result<(), GiloError> {
    image.write(output)?;
    if output.extension().is_some_and(|e| !e.eq_ignore_ascii_case("png")) {
        image.write(&output.with_extension("png"))?;
    }
    Ok(())
}

/// `gilo poisson reference`: the whole reference, or part `--shard K/N` of it.
fn reference(a: ReferenceArgs) -> Result<(), GiloError> {
    let domain = Domain::load(&a.domain)?;
    let options = WosOptions::for_domain(&domain).with_footprint(a.footprint);
    let z_bins = match a.z_bins {
        Some(b) => b,
        None => default_z_bins(&domain, a.res, a.res)?,
    };
    // A curve too short for the bins is the domain file's problem (or the bin count's).
    SpanBins::new(&domain.z_spans(), z_bins).map_err(|e| e.in_file(&a.domain))?;
    let spec = ReferenceSpec { width: a.res, height: a.res, z_bins, walks: a.walks, seed: a.seed, options };
    let start = std::time::Instant::now();
    let part = harmonic_measure_part(&domain, &spec, a.shard.unwrap_or(Shard::WHOLE))?;
    let seconds = start.elapsed().as_secs_f64();
    let counts = gilo_poisson::WosCounts::from_map(&part.counts)?;
    match a.shard {
        Some(_) => part.write(&a.output)?,
        None => gilo_core::io::ReferenceSet { shard: None, ..part }.write(&a.output)?,
    }
    println!(
        "{}",
        json!({"walks_per_second": counts.walks as f64 / seconds.max(1e-12), "steps_per_walk": counts.steps_per_walk(),
               "seconds": seconds, "capped": counts.capped, "z_bins": z_bins, "shard": a.shard.map(|s| s.to_string())})
    );
    Ok(())
}

/// `gilo poisson fit`: a fixed lobe budget, or rounds to an unseen error target
/// ([`gilo_poisson::target`]); the kernel is written atomically, then one JSON summary.
fn fit(a: FitArgs) -> Result<(), GiloError> {
    gilo_core::io::Format::from_path(&a.output)?;
    let domain = Domain::load(&a.domain)?;
    let reference = ReferenceVolume::load(&a.reference)?;
    if reference.z_spans != domain.z_spans() {
        return Err(GiloError::Format(
            "its z spans are not the domain's (a reference of another domain, or of the older boundary \
             parameter with one z per point of an open curve): remake it with gilo poisson reference"
                .into(),
        )
        .in_file(&a.reference));
    }
    let noise = reference.noise_rel_l2();
    let slicer = kernel_slicer(&domain, &reference)?;
    let config = |budget| FitConfig {
        checkpoint_every: a.checkpoint_every,
        objective: a.objective,
        ..fit_config(budget, a.iters, a.seed, reference.z_bins)
    };
    let start = std::time::Instant::now();
    let (kernel, eval, unseen, target) = match crate::fit::budget(a.gaussians, None, a.target_rel_l2, a.max_gaussians)?
    {
        Budget::TargetRelL2 { rel_l2, max_lobes } => {
            let slice_target = slice_target(rel_l2, noise);
            tracing::info!(target = rel_l2, noise, slice_target, "the kernel's error target");
            let config = config(Budget::TargetRelL2 { rel_l2: slice_target, max_lobes });
            let ckpt = checkpoint_path(&a.output);
            let first = if a.resume {
                Fitter::resume(&slicer, &config, &ckpt, a.backend)?
            } else {
                Fitter::new(&slicer, config, a.backend)?
            };
            let target = UnseenTarget { rel_l2, max_rounds: a.max_rounds };
            let t = fit_to_unseen_target(first, &slicer, &domain, &reference, &target, &mut |k, fitter| {
                if crate::fit::run_fitter(fitter, (k == 1).then_some(ckpt.as_path()))? == Outcome::Interrupted {
                    let then = if k == 1 { "continue with --resume" } else { "--resume reruns the rounds after it" };
                    eprintln!("gilo: interrupted in round {k}; checkpoint of round 1 at {} ({then})", ckpt.display());
                    std::process::exit(130);
                }
                Ok(())
            })?;
            if !t.stop.met() {
                tracing::warn!(
                    target = rel_l2,
                    unseen = t.unseen_rel_l2,
                    noise,
                    "the kernel misses the target on boundary values it never saw (exact harmonic solutions): {}; \
                         the kernel with the lowest unseen error is written",
                    t.stop
                );
            }
            let summary = json!({"target_rel_l2": rel_l2, "target_met": t.stop.met(), "stopped_because": t.stop.to_string(),
                                     "best_round": t.best_round + 1, "rounds": t.rounds});
            (t.kernel, t.eval, Some(t.unseen_rel_l2), Some(summary))
        }
        budget => {
            let (fitter, _) =
                crate::fit::run_with_checkpoints(&slicer, &config(budget), a.backend, &a.output, a.resume)?;
            let (kernel, eval) = finish_kernel(&fitter, &domain, &reference)?;
            // Measured before the kernel is written; a failure here is reported, not fatal.
            let unseen = unseen_rel_l2(&kernel, &domain, reference.width, a.backend)
                .map_err(|e| tracing::warn!(error = %e, "could not solve the exact harmonic checks"))
                .ok();
            (kernel, eval, unseen, None)
        }
    };
    write_mixture(&a.output, &kernel)?;
    let _ = std::fs::remove_file(checkpoint_path(&a.output));
    let mut summary = json!({"lobes": kernel.len(), "psnr_db": eval.psnr_db, "rel_l2": eval.rel_l2, "unseen_rel_l2": unseen,
                             "reference_noise_rel_l2": noise, "seconds": start.elapsed().as_secs_f64()});
    if let (Some(map), Some(serde_json::Value::Object(extra))) = (summary.as_object_mut(), target) {
        map.extend(extra);
    }
    println!("{summary}");
    Ok(())
}

/// Runs one `gilo poisson` subcommand.
pub fn run(cmd: PoissonCommand) -> Result<(), GiloError> {
    match cmd {
        PoissonCommand::Reference(a) => reference(a)?,
        PoissonCommand::Fit(a) => fit(a)?,
        PoissonCommand::Solve(a) => {
            let kernel = read_mixture(&a.kernel)?;
            let domain = kernel_domain(&kernel).map_err(|e| e.in_file(&a.kernel))?;
            let g = read_boundary(&a.boundary, &domain.z_spans())?;
            let settings = SolveSettings {
                method: a.method,
                cull: CullPolicy { mass_eps: a.cull_mass, sigma_k: a.cull_sigma },
                budget: (a.budget != 0.0).then_some(a.budget),
                backend: a.backend,
                normalise: !a.corrections.no_normalise,
                boundary_layer: !a.corrections.no_boundary_layer,
            };
            let solver = Solver::new(&kernel, &domain, parse_size(&a.size)?, &settings)?;
            let s = solver.solve(&g)?;
            write_with_preview(&s.image, &a.output)?;
            let unit_seconds = solver.unit_response().map(|(_, t)| t);
            let layer = solver
                .boundary_layer()
                .map(|l| json!({"pixels": l.len(), "by_line": l.linear(), "across_gap": l.gaps(), "thin_gap": l.thin_gaps(), "at_corner": l.corners(), "left_as_solved": l.skipped()}));
            println!(
                "{}",
                json!({"method": solver.method_for(&g)?.name(), "output_lobes": s.output.len(),
                       "cull": s.stats.to_json(&settings.cull), "budget": settings.budget,
                       "seconds_apply": s.seconds.0, "seconds_splat": s.seconds.1,
                       "seconds_unit_response_once": unit_seconds, "boundary_layer": layer})
            );
        }
        PoissonCommand::Wos(a) => {
            let domain = Domain::load(&a.domain)?;
            let g = read_boundary(&a.boundary, &domain.z_spans())?;
            let values = SpanValues::new(&g, &domain.z_spans())?;
            let f = |z: f64| values.eval(z);
            let (w, h) = parse_size(&a.size)?;
            let s = wos::solve(&domain, &f, w, h, a.walks, a.seed)?;
            write_with_preview(&s.image, &a.output)?;
            write_json(
                &a.output.with_extension("json"),
                &json!({"seconds": s.stats.seconds, "walks": s.stats.counts.walks}),
            )?;
            println!("{}", json!({"seconds": s.stats.seconds, "walks_per_second": s.stats.walks_per_second()}));
        }
        PoissonCommand::Check(a) => check(a)?,
        PoissonCommand::Demo(a) => crate::poisson_demo::run(a)?,
        PoissonCommand::Inverse(a) => {
            gilo_core::io::Format::from_path(&a.output)?;
            let kernel = read_mixture(&a.kernel)?;
            let domain = kernel_domain(&kernel).map_err(|e| e.in_file(&a.kernel))?;
            let target = gilo_image::Image::read(&a.target)?;
            if target.channels != 1 || target.data.iter().any(|v| !v.is_finite()) {
                return Err(GiloError::Format("the target must be a finite 1-channel image".into()).in_file(&a.target));
            }
            let opts =
                gilo_poisson::inverse::InverseOptions { lobes: a.lobes, iterations: a.iters, ..Default::default() };
            let start = std::time::Instant::now();
            let (mut g, history) = gilo_poisson::inverse::solve_inverse(&kernel, &domain, &target, &opts)?;
            g.meta.insert("provenance".into(), json!({"operation": "poisson inverse", "kernel": a.kernel.display().to_string(),
                                                      "target": a.target.display().to_string(), "final_loss": history.last()}));
            write_mixture(&a.output, &g)?;
            println!(
                "{}",
                json!({"seconds": start.elapsed().as_secs_f64(), "loss_first": history.first(), "loss_last": history.last()})
            );
        }
    }
    Ok(())
}
