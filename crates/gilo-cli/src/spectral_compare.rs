//! `gilo spectral compare SCENE --time T`: every estimator under the same time budget against
//! the dense reference (images, ΔE₀₀ images, mean and 95th-percentile ΔE₀₀, linear-sRGB
//! relative MSE, error against time on log–log axes after the paper's Fig. 27), render time
//! against maximum depth at fixed spp (after Fig. 26), and the fitted operators' own bias
//! against the measured matrices; written as report.html and report.json.

use crate::spectral_render::{SceneOptions, render_with_progress, write_film};
use clap::Args;
use gilo_core::GiloError;
use gilo_image::Image;
use gilo_report::{Axes, HtmlPage, Scale, Series, svg_plot, write_json};
use gilo_spectral::render::compare::{EqualTimeRun, Reference, equal_time, render_seconds};
use gilo_spectral::render::estimator::Estimator;
use gilo_spectral::render::film::RenderSettings;
use gilo_spectral::render::scene::Scene;
use indicatif::ProgressBar;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};

/// The estimators compared by default, in report order.
pub const COMPARED: &str = "hwss,bwd,fwd,fwd-transpose,fwd-mc,bwd-mc";

/// What one comparison does (shared by `compare` and `demo`).
#[derive(Args, Clone)]
pub struct CompareOptions {
    /// Render seconds per estimator.
    #[arg(long, default_value_t = 10.0)]
    pub time: f64,
    /// Estimators to compare.
    #[arg(long, default_value = COMPARED)]
    pub estimators: String,
    /// Samples per pixel of the reference (another seed than the estimators').
    #[arg(long, default_value_t = 512)]
    pub reference_spp: u32,
    /// Depths of the time-against-depth figure (empty: none).
    #[arg(long, default_value = "1,2,3,4,5,6,7,8")]
    pub depths: String,
    /// Samples per pixel of the time-against-depth figure.
    #[arg(long, default_value_t = 1)]
    pub depth_spp: u32,
    /// An estimator's depth sweep stops once a render would take longer than this, seconds.
    #[arg(long, default_value_t = 20.0)]
    pub depth_cap: f64,
}

/// `gilo spectral compare` arguments.
#[derive(Args)]
pub struct CompareArgs {
    #[command(flatten)]
    scene: SceneOptions,
    #[command(flatten)]
    options: CompareOptions,
    /// Output folder (report.html, report.json, images).
    #[arg(short, long)]
    out: PathBuf,
}

/// The machine's 1-minute load average (Linux), for the report.
pub fn load_average() -> Option<f64> {
    std::fs::read_to_string("/proc/loadavg").ok()?.split_whitespace().next()?.parse().ok()
}

/// A load average for the page, or "n/a".
fn shown(load: Option<f64>) -> String {
    load.map_or("n/a".into(), |l| format!("{l:.2}"))
}

/// A ΔE₀₀ image, colour-mapped over `[0, hi]`.
fn write_delta_e(de: &[f64], (w, h): (u32, u32), hi: f64, path: &Path) -> Result<(), GiloError> {
    Image::from_data(w, h, 1, de.iter().map(|v| *v as f32).collect())?.write_png_range(path, 0.0, hi as f32)
}

/// One estimator's time against depth: `(estimator, [(depth, seconds)], why it stopped)`.
type DepthSeries = (Estimator, Vec<(usize, f64)>, Option<String>);

/// Time against depth for each estimator.
fn depth_sweep(
    scene: &Scene,
    estimators: &[Estimator],
    o: &CompareOptions,
    seed: u64,
) -> Result<Vec<DepthSeries>, GiloError> {
    let mut out = Vec::new();
    if o.depths.trim().is_empty() {
        return Ok(out);
    }
    let depths: Vec<usize> = crate::args::parse_list(&o.depths, "--depths")?;
    let bar = ProgressBar::new((estimators.len() * depths.len()) as u64);
    for &e in estimators {
        let (mut points, mut stopped): (Vec<(usize, f64)>, Option<String>) = (Vec::new(), None);
        for &d in &depths {
            bar.set_message(format!("time against depth: {e} at depth {d}"));
            bar.inc(1);
            if stopped.is_some() {
                continue;
            }
            // Predict from the growth so far; an exponential estimator stops before the cap.
            let predicted = match points.as_slice() {
                [.., (_, a), (_, b)] => b * (b / a.max(1e-9)),
                [.., (_, b)] => *b,
                [] => 0.0,
            };
            if predicted > o.depth_cap {
                stopped = Some(format!("depth {d}: predicted {predicted:.0} s > cap {} s", o.depth_cap));
                continue;
            }
            match render_seconds(scene, &RenderSettings { estimator: e, max_depth: d, seed }, o.depth_spp) {
                Ok(s) => points.push((d, s)),
                Err(err) => stopped = Some(format!("depth {d}: {err}")),
            }
        }
        tracing::info!(estimator = %e, ?points, "time against depth");
        out.push((e, points, stopped));
    }
    bar.finish_and_clear();
    Ok(out)
}

/// Runs one comparison into `dir` (images under it, named with `prefix`), adds its section to
/// `page`, and returns its JSON record.
pub fn compare_scene(
    scene: &mut Scene,
    max_depth: usize,
    seed: u64,
    o: &CompareOptions,
    dir: &Path,
    prefix: &str,
    page: &mut HtmlPage,
) -> Result<Value, GiloError> {
    let estimators: Vec<Estimator> =
        o.estimators.split(',').map(|s| s.trim().parse()).collect::<Result<_, GiloError>>()?;
    if !(o.time > 0.0 && o.time.is_finite()) || o.reference_spp == 0 || o.depth_spp == 0 {
        return Err(GiloError::InvalidArgument("--time, --reference-spp and --depth-spp must be positive".into()));
    }
    let load_before = load_average();
    // The reference: another seed, so its noise is independent of every estimator's.
    let ref_settings = RenderSettings { estimator: Estimator::Reference, max_depth, seed: seed ^ 0x5EED };
    let (ref_film, ref_seconds) = render_with_progress(scene, &ref_settings, o.reference_spp, "reference")?;
    let reference = Reference::new(&ref_film);
    let ref_floor = reference.own_rel_mse();
    let (mut runs, mut skipped): (Vec<EqualTimeRun>, Vec<(Estimator, String)>) = (Vec::new(), Vec::new());
    for &e in &estimators {
        let bar = ProgressBar::new_spinner();
        bar.set_message(format!("{e}: equal time {} s", o.time));
        let run =
            equal_time(scene, &RenderSettings { estimator: e, max_depth, seed }, o.time, &reference, &|spp, s| {
                bar.set_message(format!("{e}: {spp} spp in {s:.1} s"))
            });
        bar.finish_and_clear();
        match run {
            Ok(run) => {
                tracing::info!(estimator = %e, spp = run.film.spp, seconds = run.seconds(), error = ?run.error(), "equal time");
                runs.push(run);
            }
            // An exact closed form past its lobe cap is reported, not fatal.
            Err(err) if e.exact_closed_form() => {
                tracing::warn!(estimator = %e, "left out: {err}");
                skipped.push((e, err.to_string()));
            }
            Err(err) => return Err(err),
        }
    }
    // The fitted operators' bias: the reference with the measured matrices, on the same paths.
    let bias = if scene.measured.iter().any(Option::is_some) {
        let fitted: Vec<_> = scene.materials.iter().map(|m| m.dense.clone()).collect();
        for (m, measured) in scene.materials.iter_mut().zip(&scene.measured) {
            if let Some(d) = measured {
                m.dense = d.clone();
            }
        }
        let measured = render_with_progress(scene, &ref_settings, o.reference_spp, "reference, measured matrices");
        for (m, d) in scene.materials.iter_mut().zip(fitted) {
            m.dense = d;
        }
        let (film, _) = measured?;
        let truth = Reference::new(&film);
        Some(truth.error(&reference.mean))
    } else {
        None
    };
    let sweep = depth_sweep(scene, &estimators, o, seed)?;
    let load_after = load_average();

    // Images.
    write_film(&ref_film, dir, &format!("{prefix}reference_"))?;
    // One ΔE scale for all: HWSS's 95th percentile (the baseline), else the largest.
    let de_hi = runs
        .iter()
        .find(|r| r.estimator == Estimator::Hwss)
        .map_or_else(|| runs.iter().map(|r| r.error().p95_delta_e).fold(1e-6, f64::max), |r| r.error().p95_delta_e)
        .max(1e-6);
    for r in &runs {
        write_film(&r.film, dir, &format!("{prefix}{}_", r.estimator))?;
        write_delta_e(
            &reference.delta_e(&r.film.mean()),
            scene.size,
            de_hi,
            &dir.join(format!("{prefix}{}_de.png", r.estimator)),
        )?;
    }
    // The page.
    let hwss = runs.iter().find(|r| r.estimator == Estimator::Hwss).map(|r| r.error());
    let (w, h) = scene.size;
    page.key_values(&[
        ("image".into(), format!("{w}×{h}, max depth {max_depth}")),
        ("time budget per estimator".into(), format!("{} s", o.time)),
        (
            "reference".into(),
            format!("{} spp dense 5 nm, {ref_seconds:.1} s, its own rel MSE ≈ {ref_floor:.2e}", o.reference_spp),
        ),
        ("threads".into(), rayon::current_num_threads().to_string()),
        ("load average (1 min) before / after".into(), format!("{} / {}", shown(load_before), shown(load_after))),
    ]);
    let rows: Vec<Vec<String>> = runs
        .iter()
        .map(|r| {
            let e = r.error();
            vec![
                r.estimator.to_string(),
                r.film.spp.to_string(),
                format!("{:.2}", r.seconds()),
                format!("{:.0}", r.paths_per_second()),
                format!("{:.3}", e.mean_delta_e),
                format!("{:.3}", e.p95_delta_e),
                format!("{:.3e}", e.rel_mse),
                format!("{:.3e}", e.raw_rel_mse),
                hwss.map_or("–".into(), |h| format!("{:.3}", e.rel_mse / h.rel_mse)),
            ]
        })
        .collect();
    page.table(
        &[
            "estimator",
            "spp",
            "seconds",
            "paths/s",
            "mean ΔE00",
            "p95 ΔE00",
            "rel MSE",
            "raw rel MSE",
            "rel MSE / HWSS",
        ],
        &rows,
    );
    let captions: Vec<(String, String)> =
        std::iter::once(("reference".to_string(), format!("{prefix}reference_preview.png")))
            .chain(runs.iter().flat_map(|r| {
                [
                    (format!("{} ({} spp)", r.estimator, r.film.spp), format!("{prefix}{}_preview.png", r.estimator)),
                    (format!("{} ΔE00 (0–{de_hi:.1})", r.estimator), format!("{prefix}{}_de.png", r.estimator)),
                ]
            }))
            .collect();
    page.images(&captions.iter().map(|(a, b)| (a.as_str(), b.as_str())).collect::<Vec<_>>());
    let log = Axes { x_label: "render seconds", y_label: "rel MSE (linear sRGB)", x: Scale::Log, y: Scale::Log };
    let series = |f: fn(&gilo_spectral::render::compare::ColourError) -> f64| -> Vec<Series> {
        runs.iter()
            .enumerate()
            .map(|(i, r)| {
                Series::line(r.estimator.name(), r.checkpoints.iter().map(|c| (c.seconds, f(&c.error))).collect(), i)
            })
            .collect()
    };
    let mut figures = vec![
        svg_plot("relative MSE against time", log, &series(|e| e.rel_mse)),
        svg_plot("mean ΔE00 against time", Axes { y_label: "mean ΔE00", ..log }, &series(|e| e.mean_delta_e)),
    ];
    if !sweep.is_empty() {
        let s: Vec<Series> = sweep
            .iter()
            .enumerate()
            .map(|(i, (e, p, _))| Series::line(e.name(), p.iter().map(|&(d, t)| (d as f64, t)).collect(), i))
            .collect();
        let axes = Axes {
            x_label: "max depth",
            y_label: &format!("seconds for {} spp", o.depth_spp),
            x: Scale::Linear,
            y: Scale::Log,
        };
        figures.push(svg_plot("render time against depth", axes, &s));
    }
    page.figures(&figures);
    if let Some(b) = bias {
        page.paragraph(&format!(
            "Fitted-operator bias (the dense reference with the fitted operators against the same with the measured \
             matrices, same paths): mean ΔE00 {:.3}, p95 ΔE00 {:.3}, rel MSE {:.3e}.",
            b.mean_delta_e, b.p95_delta_e, b.raw_rel_mse
        ));
    }
    for (e, why) in &skipped {
        page.paragraph(&format!("{e}: left out of the equal-time comparison: {why}."));
    }
    for (e, _, stopped) in &sweep {
        if let Some(why) = stopped {
            page.paragraph(&format!("{e}: time against depth stopped at {why}."));
        }
    }
    Ok(json!({
        "size": [w, h],
        "max_depth": max_depth,
        "time_budget": o.time,
        "threads": rayon::current_num_threads(),
        "load_average": [load_before, load_after],
        "reference": {"spp": o.reference_spp, "seconds": ref_seconds, "own_rel_mse": ref_floor},
        "estimators": runs.iter().map(|r| json!({
            "estimator": r.estimator.name(),
            "spp": r.film.spp,
            "seconds": r.seconds(),
            "paths_per_second": r.paths_per_second(),
            "error": r.error(),
            "checkpoints": r.checkpoints,
        })).collect::<Vec<_>>(),
        "fitted_operator_bias": bias,
        "left_out": skipped.iter().map(|(e, why)| json!({"estimator": e.name(), "why": why})).collect::<Vec<_>>(),
        "time_against_depth": sweep.iter().map(|(e, p, s)| json!({"estimator": e.name(), "points": p, "stopped": s})).collect::<Vec<_>>(),
    }))
}

/// Runs `gilo spectral compare`.
pub fn run(a: CompareArgs) -> Result<(), GiloError> {
    let (mut scene, max_depth) = a.scene.load()?;
    std::fs::create_dir_all(&a.out).map_err(|e| GiloError::Io(e).in_file(&a.out))?;
    let mut page = HtmlPage::new("gilo spectral compare");
    page.heading(&format!("{}", a.scene.scene.display()));
    let record = compare_scene(&mut scene, max_depth, a.scene.seed, &a.options, &a.out, "", &mut page)?;
    write_json(&a.out.join("report.json"), &record)?;
    let html = a.out.join("report.html");
    page.write(&html)?;
    println!("{}", json!({"report": html.display().to_string()}));
    Ok(())
}

/// `gilo spectral demo` arguments.
#[derive(Args)]
pub struct DemoArgs {
    /// Output folder (report.html, report.json, the scenes, images).
    #[arg(short, long, default_value = "gilo-spectral-demo")]
    out: PathBuf,
    /// Render seconds per estimator and scene.
    #[arg(long, default_value_t = 15.0)]
    time: f64,
    /// Samples per pixel of each reference.
    #[arg(long, default_value_t = 4096)]
    reference_spp: u32,
    /// Seed of every random choice.
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

/// Runs `gilo spectral demo`: both shipped scenes compared, one report.
pub fn demo(a: DemoArgs) -> Result<(), GiloError> {
    let start = std::time::Instant::now();
    let scenes = gilo_spectral::render::shipped::write_scenes(&a.out.join("scenes"))?;
    let mut page = HtmlPage::new("gilo spectral demo");
    page.paragraph(
        "Closed-form spectral integration against hero-wavelength spectral sampling with fluorescence, at equal \
         render time, against a dense 5 nm reference with no wavelength noise (after the paper's Figs. 25–27). \
         Every number was measured in this run on this machine.",
    );
    let mut record = serde_json::Map::new();
    for (name, path, depths) in [("direct", &scenes.direct, ""), ("gi", &scenes.gi, "1,2,3,4,5,6,7,8")] {
        let mut scene = Scene::read(path)?;
        let max_depth = scene.max_depth;
        let o = CompareOptions {
            time: a.time,
            estimators: COMPARED.into(),
            reference_spp: a.reference_spp,
            depths: depths.into(),
            depth_spp: 4,
            depth_cap: 20.0,
        };
        page.heading(&format!("{name}: {}", path.display()));
        record.insert(
            name.into(),
            compare_scene(&mut scene, max_depth, a.seed, &o, &a.out, &format!("{name}_"), &mut page)?,
        );
    }
    let seconds = start.elapsed().as_secs_f64();
    record.insert("seconds".into(), json!(seconds));
    page.paragraph(&format!("The whole demo took {seconds:.0} s."));
    write_json(&a.out.join("report.json"), &Value::Object(record))?;
    let html = a.out.join("report.html");
    page.write(&html)?;
    println!("{}", json!({"report": html.display().to_string(), "seconds": seconds}));
    Ok(())
}
