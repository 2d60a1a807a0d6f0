//! `gilo bench fit`: the quality table of issue 4. Each environment map is fitted at 256×128 with
//! 25, 100 and 400 lobes and compared with the equal-float baseline (box-downsample, bilinear
//! upsample): PSNR of ln(1+x) and relative L2 of linear radiance, plus time and the sun check.

use clap::Args;
use gilo_core::GiloError;
use gilo_fit::fit::FitConfig;
use gilo_fit::quality::{box_downsample, compare_with_baseline};
use gilo_fit::tone::Tone;
use gilo_image::Image;
use serde_json::json;
use std::path::PathBuf;

/// Options of `gilo bench fit`.
#[derive(Args)]
pub struct BenchFitArgs {
    /// Environment maps (EXR); default: the four in ../shared/data/envmaps.
    maps: Vec<PathBuf>,
    /// Lobe budgets.
    #[arg(long, value_delimiter = ',', default_value = "25,100,400")]
    lobes: Vec<usize>,
    /// Iterations per fit.
    #[arg(long, default_value_t = 1500)]
    iters: usize,
    /// Fit size.
    #[arg(long, default_value = "256x128")]
    size: String,
    /// Also write the table as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Write report.html with plots of error against lobes and time here.
    #[arg(long)]
    report: Option<PathBuf>,
}

/// The sun check: the compact lobe's distance from the peak, "none", or "no sun" for a map
/// without a compact peak.
fn sun_cell(r: &gilo_fit::quality::QualityRow) -> String {
    match (r.has_sun, r.sun_lobe_distance_px) {
        (false, _) => "no sun".into(),
        (true, Some(d)) => format!("{d:.1} px"),
        (true, None) => "none".into(),
    }
}

/// Runs the quality table.
pub fn run(a: BenchFitArgs) -> Result<(), GiloError> {
    let maps = if a.maps.is_empty() {
        ["city", "courtyard", "forest", "studio"]
            .iter()
            .map(|n| PathBuf::from(format!("../shared/data/envmaps/{n}.exr")))
            .collect()
    } else {
        a.maps.clone()
    };
    let (w, h) = crate::args::parse_size(&a.size)?;
    let config = FitConfig { iterations: a.iters, tone: Tone::Log1p, ..Default::default() };
    println!(
        "{:<12} {:>6} {:>7} | {:>9} {:>8} | {:>7} {:>9} {:>8} | {:>7} {:>9}",
        "map", "lobes", "floats", "PSNR fit", "relL2", "grid", "PSNR base", "relL2", "time s", "sun lobe"
    );
    let mut rows = Vec::new();
    let mut table: Vec<(String, gilo_fit::quality::QualityRow)> = Vec::new();
    for map in &maps {
        let img = Image::read(map)?;
        let img = box_downsample(&img, w, h).map_err(|e| e.in_file(map))?;
        let name = map.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        for &n in &a.lobes {
            let r = compare_with_baseline(&img, n, &config, gilo_raster::render::Backend::Cpu)?;
            println!(
                "{name:<12} {:>6} {:>7} | {:>9.2} {:>8.4} | {:>7} {:>9.2} {:>8.4} | {:>7.1} {:>9}",
                r.lobes,
                r.floats,
                r.fit_psnr_log1p,
                r.fit_rel_l2,
                format!("{}x{}", r.baseline_grid.0, r.baseline_grid.1),
                r.baseline_psnr_log1p,
                r.baseline_rel_l2,
                r.seconds,
                sun_cell(&r)
            );
            rows.push(json!({"map": name, "row": r}));
            table.push((name.clone(), r));
        }
    }
    if let Some(dir) = &a.report {
        write_report(dir, &table)?;
    }
    if let Some(p) = a.json {
        gilo_report::write_json(
            &p,
            &json!({"bench": "fit quality", "size": a.size, "iterations": a.iters, "rows": rows}),
        )?;
    }
    Ok(())
}

/// Plots PSNR and relative L2 against floats for fit and baseline, and time against PSNR.
fn write_report(dir: &std::path::Path, table: &[(String, gilo_fit::quality::QualityRow)]) -> Result<(), GiloError> {
    use gilo_report::html::write_html;
    use gilo_report::plot::{Axes, Scale, Series, svg_plot};
    std::fs::create_dir_all(dir).map_err(|e| GiloError::Io(e).in_file(dir))?;
    let mut names: Vec<&String> = table.iter().map(|(n, _)| n).collect();
    names.dedup();
    // One colour per map; the baseline shares its map's colour.
    let series = |f: &dyn Fn(&gilo_fit::quality::QualityRow) -> (f64, f64), suffix: &str| -> Vec<Series> {
        names
            .iter()
            .enumerate()
            .map(|(k, n)| {
                let points = table.iter().filter(|(m, _)| m == *n).map(|(_, r)| f(r)).collect();
                Series::line(format!("{n} {suffix}").trim_end(), points, k)
            })
            .collect()
    };
    let mut psnr = series(&|r| (r.floats as f64, r.fit_psnr_log1p), "fit");
    psnr.extend(series(&|r| (r.floats as f64, r.baseline_psnr_log1p), "baseline"));
    let mut rel = series(&|r| (r.floats as f64, r.fit_rel_l2), "fit");
    rel.extend(series(&|r| (r.floats as f64, r.baseline_rel_l2), "baseline"));
    let speed = series(&|r| (r.seconds, r.fit_psnr_log1p), "");
    let axes = |x_label, y_label, y| Axes { x_label, y_label, x: Scale::Linear, y };
    let figures = [
        svg_plot("PSNR of ln(1+x) against stored floats", axes("floats", "dB", Scale::Linear), &psnr),
        svg_plot("Relative L2 of linear radiance against stored floats", axes("floats", "rel L2", Scale::Log), &rel),
        svg_plot(
            "Speed against error: fit time and PSNR",
            Axes { x_label: "seconds", y_label: "dB", x: Scale::Log, y: Scale::Linear },
            &speed,
        ),
    ];
    let rows: Vec<(String, String)> = table
        .iter()
        .map(|(n, r)| {
            (
                format!("{n}, {} lobes ({} floats)", r.lobes, r.floats),
                format!(
                    "fit {:.2} dB / relL2 {:.4}; baseline {}x{} {:.2} dB / {:.4}; {:.1} s; sun lobe {}",
                    r.fit_psnr_log1p,
                    r.fit_rel_l2,
                    r.baseline_grid.0,
                    r.baseline_grid.1,
                    r.baseline_psnr_log1p,
                    r.baseline_rel_l2,
                    r.seconds,
                    sun_cell(r)
                ),
            )
        })
        .collect();
    write_html(&dir.join("report.html"), "gilo fit quality against the equal-float baseline", &figures, &[], &rows)
}
