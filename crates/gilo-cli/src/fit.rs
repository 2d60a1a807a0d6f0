//! `gilo fit image|volume`: fit a 2D mixture to an image, or a 3D mixture to a stack of slices
//! through conditioning at z, with checkpoints, `--resume`, Ctrl-C, a progress bar and a report.

use clap::{Args, Subcommand};
use gilo_core::io::write_mixture;
use gilo_core::{GiloError, Mixture};
use gilo_fit::fit::{Budget, Evaluation, FitConfig, Fitter, Outcome, checkpoint_path};
use gilo_fit::slicer::{ImageSlicer, Slicer, VolumeSlicer};
use gilo_fit::tone::Tone;
use gilo_image::Image;
use gilo_raster::render::Backend;
use gilo_report::html::write_html;
use gilo_report::plot::{Axes, Scale, Series, svg_plot};
use gilo_report::write_json;
use indicatif::{ProgressBar, ProgressStyle};
use serde_json::json;
use std::path::{Path, PathBuf};
use std::sync::Once;
use std::sync::atomic::{AtomicBool, Ordering};

/// The `gilo fit` subcommands.
#[derive(Subcommand)]
pub enum FitCommand {
    /// Fits a 2D mixture over [0,1]² to an image (EXR or PNG); channels follow the image.
    Image(FitImageArgs),
    /// Fits a 3D mixture to a stack of 2D slices (z = (k + ½)/K), through conditioning at z.
    Volume(FitVolumeArgs),
}

/// Options shared by both fits.
#[derive(Args)]
pub struct FitOptions {
    /// Fixed lobe budget.
    #[arg(long, conflicts_with_all = ["target_psnr", "target_rel_l2"], required_unless_present_any = ["target_psnr", "target_rel_l2"])]
    gaussians: Option<usize>,
    /// Grow the model until this PSNR (dB, of the tone-mapped values) is reached.
    #[arg(long, conflicts_with = "target_rel_l2")]
    target_psnr: Option<f64>,
    /// Grow the model until the relative L2 error of the linear values falls to this.
    #[arg(long)]
    target_rel_l2: Option<f64>,
    /// Lobe cap for --target-psnr / --target-rel-l2.
    #[arg(long, default_value_t = 2000)]
    max_gaussians: usize,
    /// Iteration cap.
    #[arg(long, default_value_t = 1500)]
    iters: usize,
    /// Seed of every random choice.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Where the rasteriser runs.
    #[arg(long, value_enum, default_value_t = Backend::default())]
    backend: Backend,
    /// Loss tone curve [default: log1p for EXR input, linear otherwise].
    #[arg(long, value_enum)]
    tone: Option<Tone>,
    /// Output mixture (.json or .safetensors).
    #[arg(short, long)]
    output: PathBuf,
    /// Also write a preview render here (PNG or EXR).
    #[arg(long)]
    preview: Option<PathBuf>,
    /// Resume from the checkpoint beside the output.
    #[arg(long)]
    resume: bool,
    /// Checkpoint every this many iterations.
    #[arg(long, default_value_t = 200)]
    checkpoint_every: usize,
    /// Mean learning rate (domain units).
    #[arg(long, default_value_t = FitConfig::default().lr_mean)]
    lr_mean: f64,
    /// Cholesky learning rate (log-diagonal, normalised off-diagonal).
    #[arg(long, default_value_t = FitConfig::default().lr_cholesky)]
    lr_cholesky: f64,
    /// Weight learning rate, in θ of w = a·sinh θ (relative for |w| ≫ a, the median initial |w|).
    #[arg(long, default_value_t = FitConfig::default().lr_weight)]
    lr_weight: f64,
    /// Folder for report.json, report.html and images (default: OUTPUT's folder).
    #[arg(long)]
    report: Option<PathBuf>,
}

/// `gilo fit image` arguments.
#[derive(Args)]
pub struct FitImageArgs {
    /// Input image (.exr or .png).
    input: PathBuf,
    /// Box-downsample the input to WxH first (integer factors), e.g. 256x128.
    #[arg(long)]
    size: Option<String>,
    #[command(flatten)]
    options: FitOptions,
}

/// `gilo fit volume` arguments.
#[derive(Args)]
pub struct FitVolumeArgs {
    /// Slice images in z order, or one folder whose images are taken in name order.
    #[arg(required = true)]
    slices: Vec<PathBuf>,
    #[command(flatten)]
    options: FitOptions,
}

fn is_exr(p: &Path) -> bool {
    p.extension().and_then(|e| e.to_str()).is_some_and(|e| e.eq_ignore_ascii_case("exr"))
}

fn read_image(p: &Path) -> Result<Image, GiloError> {
    let img = Image::read(p)?;
    if img.data.iter().any(|v| !v.is_finite()) {
        return Err(GiloError::NonFinite("the image has NaN or infinite pixels".into()).in_file(p));
    }
    Ok(img)
}

/// The model-size rule from exactly one of `--gaussians`, `--target-psnr`, `--target-rel-l2`.
pub fn budget(
    gaussians: Option<usize>,
    target_psnr: Option<f64>,
    target_rel_l2: Option<f64>,
    max_lobes: usize,
) -> Result<Budget, GiloError> {
    match (gaussians, target_psnr, target_rel_l2) {
        (Some(n), None, None) => Ok(Budget::Lobes(n)),
        (None, Some(psnr_db), None) => Ok(Budget::TargetPsnr { psnr_db, max_lobes }),
        (None, None, Some(rel_l2)) => Ok(Budget::TargetRelL2 { rel_l2, max_lobes }),
        _ => Err(GiloError::InvalidArgument(
            "give exactly one of --gaussians N, --target-psnr DB, --target-rel-l2 E".into(),
        )),
    }
}

fn config(o: &FitOptions, hdr: bool) -> Result<(FitConfig, Backend), GiloError> {
    let budget = budget(o.gaussians, o.target_psnr, o.target_rel_l2, o.max_gaussians)?;
    let tone = o.tone.unwrap_or(if hdr { Tone::Log1p } else { Tone::Linear });
    let cfg = FitConfig {
        budget,
        iterations: o.iters,
        seed: o.seed,
        tone,
        checkpoint_every: o.checkpoint_every,
        lr_mean: o.lr_mean,
        lr_cholesky: o.lr_cholesky,
        lr_weight: o.lr_weight,
        ..Default::default()
    };
    Ok((cfg, o.backend))
}

/// Runs one `gilo fit` subcommand.
pub fn run(cmd: FitCommand) -> Result<(), GiloError> {
    match cmd {
        FitCommand::Image(a) => {
            let mut img = read_image(&a.input)?;
            if let Some(size) = &a.size {
                let (w, h) = crate::args::parse_size(size)?;
                img = gilo_fit::quality::box_downsample(&img, w, h).map_err(|e| e.in_file(&a.input))?;
            }
            let slicer = ImageSlicer::new(img).map_err(|e| e.in_file(&a.input))?;
            fit(&slicer, &a.options, is_exr(&a.input), &a.input.display().to_string())
        }
        FitCommand::Volume(a) => {
            let paths = slice_paths(&a.slices)?;
            let images = paths.iter().map(|p| read_image(p)).collect::<Result<Vec<_>, _>>()?;
            let slicer = VolumeSlicer::new(images, None)?;
            fit(&slicer, &a.options, paths.iter().all(|p| is_exr(p)), &format!("{} slices", paths.len()))
        }
    }
}

fn slice_paths(args: &[PathBuf]) -> Result<Vec<PathBuf>, GiloError> {
    if let [dir] = args
        && dir.is_dir()
    {
        let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
            .map_err(|e| GiloError::Io(e).in_file(dir))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.extension()
                    .and_then(|e| e.to_str())
                    .is_some_and(|e| ["exr", "png"].contains(&e.to_ascii_lowercase().as_str()))
            })
            .collect();
        v.sort();
        if v.is_empty() {
            return Err(GiloError::InvalidArgument("no .exr or .png slices in the folder".into()).in_file(dir));
        }
        return Ok(v);
    }
    Ok(args.to_vec())
}

/// Runs a fit with checkpoints beside `output` (every `cfg.checkpoint_every` iterations, and on
/// Ctrl-C, which exits 130), resuming from that checkpoint when `resume` is set, with a progress
/// bar. Returns the finished fitter and the seconds this run took.
pub fn run_with_checkpoints<'a>(
    slicer: &'a dyn Slicer,
    cfg: &FitConfig,
    backend: Backend,
    output: &Path,
    resume: bool,
) -> Result<(Fitter<'a>, f64), GiloError> {
    let ckpt = checkpoint_path(output);
    let mut fitter =
        if resume { Fitter::resume(slicer, cfg, &ckpt, backend)? } else { Fitter::new(slicer, cfg.clone(), backend)? };
    let start = std::time::Instant::now();
    if run_fitter(&mut fitter, Some(&ckpt))? == Outcome::Interrupted {
        eprintln!("gilo: interrupted; checkpoint written to {} (continue with --resume)", ckpt.display());
        std::process::exit(130);
    }
    Ok((fitter, start.elapsed().as_secs_f64()))
}

/// Set by Ctrl-C; the handler is installed on first use, once per process.
pub fn stop_flag() -> &'static AtomicBool {
    static STOP: AtomicBool = AtomicBool::new(false);
    static HANDLER: Once = Once::new();
    HANDLER.call_once(|| {
        if let Err(e) = ctrlc::set_handler(|| STOP.store(true, Ordering::SeqCst)) {
            tracing::warn!("Ctrl-C handler unavailable: {e}");
        }
    });
    &STOP
}

/// Runs `fitter` until it finishes or Ctrl-C stops it (checkpoints to `checkpoint`, if given,
/// as the fit's settings ask and on Ctrl-C), with a progress bar.
pub fn run_fitter(fitter: &mut Fitter, checkpoint: Option<&Path>) -> Result<Outcome, GiloError> {
    let iterations = fitter.state().config.iterations;
    let bar = ProgressBar::new(iterations as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} [{elapsed_precise}<{eta_precise}] {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_position(fitter.state().iteration as u64);
    let outcome = fitter.run(checkpoint, stop_flag(), &mut |p| {
        bar.set_position(p.iteration as u64);
        bar.set_message(format!(
            "loss {:.4e}  PSNR {}  relL2 {}  lobes {}",
            p.loss,
            p.psnr.map_or("-".into(), |v| format!("{v:.2} dB")),
            p.rel_l2.map_or("-".into(), |v| format!("{v:.4}")),
            p.lobes
        ));
    })?;
    bar.finish_and_clear();
    Ok(outcome)
}

fn fit(slicer: &dyn Slicer, o: &FitOptions, hdr: bool, source: &str) -> Result<(), GiloError> {
    gilo_core::io::Format::from_path(&o.output)?;
    let (cfg, backend) = config(o, hdr)?;
    let (fitter, seconds) = run_with_checkpoints(slicer, &cfg, backend, &o.output, o.resume)?;
    let mut m: Mixture = fitter.mixture()?;
    let eval = fitter.evaluate()?;
    let state = fitter.state();
    m.meta.insert(
        "provenance".into(),
        json!({"tool": format!("gilo {}", env!("CARGO_PKG_VERSION")), "operation": "fit", "source": source,
               "seed": cfg.seed, "iterations": state.iteration, "psnr_db": eval.psnr_db,
               "rel_l2": eval.rel_l2, "tone": format!("{:?}", cfg.tone),
               "domain": [0.0, 0.0, 1.0, 1.0]}),
    );
    write_mixture(&o.output, &m)?;
    if let Some(p) = &o.preview {
        fitter.render_slice(0)?.write(p)?;
    }
    write_report(&fitter, o, &eval, seconds)?;
    let _ = std::fs::remove_file(checkpoint_path(&o.output));
    println!(
        "{}",
        json!({"lobes": m.len(), "psnr_db": eval.psnr_db, "rel_l2": eval.rel_l2, "iterations": state.iteration,
               "seconds": seconds})
    );
    Ok(())
}

fn write_report(fitter: &Fitter, o: &FitOptions, eval: &Evaluation, seconds: f64) -> Result<(), GiloError> {
    let dir = o.report.clone().unwrap_or_else(|| o.output.parent().map(Path::to_path_buf).unwrap_or_default());
    let dir = if dir.as_os_str().is_empty() { PathBuf::from(".") } else { dir };
    std::fs::create_dir_all(&dir).map_err(|e| GiloError::Io(e).in_file(&dir))?;
    let fitted = fitter.render_slice(0)?;
    let reference = fitter.slice_reference(0)?;
    // The error as the loss sees it: |t(fit) − t(reference)|, mean over channels.
    let tone = fitter.state().config.tone;
    let error = Image::from_data(
        fitted.width,
        fitted.height,
        1,
        fitted
            .data
            .chunks_exact(fitted.channels)
            .zip(reference.data.chunks_exact(reference.channels))
            .map(|(a, b)| {
                a.iter().zip(b).map(|(x, y)| (tone.apply(*x) - tone.apply(*y)).abs()).sum::<f32>() / a.len() as f32
            })
            .collect(),
    )?;
    fitted.write(&dir.join("fitted.png"))?;
    reference.write(&dir.join("reference.png"))?;
    error.write(&dir.join("error.png"))?;
    let h = &fitter.state().history;
    let loss: Vec<(f64, f64)> = h.iter().map(|p| (p.iteration as f64, p.loss)).collect();
    let psnr_curve: Vec<(f64, f64)> = h.iter().filter_map(|p| p.psnr.map(|v| (p.iteration as f64, v))).collect();
    let lobes_psnr: Vec<(f64, f64)> = h.iter().filter_map(|p| p.psnr.map(|v| (p.lobes as f64, v))).collect();
    let lobes_rel: Vec<(f64, f64)> = h.iter().filter_map(|p| p.rel_l2.map(|v| (p.lobes as f64, v))).collect();
    let axes = |x_label, y_label, y| Axes { x_label, y_label, x: Scale::Linear, y };
    let figures = [
        svg_plot("Training loss", axes("iteration", "L1 + λ D-SSIM", Scale::Log), &[Series::line("loss", loss, 0)]),
        svg_plot("PSNR", axes("iteration", "dB", Scale::Linear), &[Series::line("PSNR", psnr_curve, 0)]),
        svg_plot(
            "Error against model size",
            axes("lobes", "PSNR (dB)", Scale::Linear),
            &[Series::line("fit", lobes_psnr, 0)],
        ),
        svg_plot(
            "Linear error against model size",
            axes("lobes", "relative L2", Scale::Log),
            &[Series::line("fit", lobes_rel, 0)],
        ),
    ];
    let rows = vec![
        ("lobes".to_string(), fitter.state().params.len().to_string()),
        ("PSNR (tone-mapped, dB)".into(), format!("{:.3}", eval.psnr_db)),
        ("relative L2 (linear)".into(), format!("{:.4}", eval.rel_l2)),
        ("iterations".into(), fitter.state().iteration.to_string()),
        ("time (s)".into(), format!("{seconds:.2}")),
    ];
    write_html(
        &dir.join("report.html"),
        "gilo fit",
        &figures,
        &[
            ("fitted (slice 0)", "fitted.png"),
            ("reference (slice 0)", "reference.png"),
            ("|t(fit) − t(reference)| (slice 0)", "error.png"),
        ],
        &rows,
    )?;
    write_json(
        &dir.join("report.json"),
        &json!({"lobes": fitter.state().params.len(), "psnr_db": eval.psnr_db, "rel_l2": eval.rel_l2, "seconds": seconds,
                "iterations": fitter.state().iteration, "config": fitter.state().config, "history": h}),
    )
}
