//! `gilo poisson demo`: the Poisson experiment of [`gilo_poisson::demo`] on `disk`, `star`,
//! `occluder` (a square with a slanted bar inside: two curves), `open-curve` (a slit) and
//! `octopus` (curled arms that taper below a pixel, the paper's timing shape)
//! with the shipped kernels (or refitted ones), written as `report.html` + `report.json`.

use clap::Args;
use gilo_core::{GiloError, Mixture};
use gilo_poisson::Domain;
use gilo_poisson::demo::{DemoConfig, DomainRun, Step};
use gilo_poisson::kernel::{
    COMPLEX_RECIPE, DISK_RECIPE, KernelRecipe, OCTOPUS_RECIPE, OPEN_CURVE_RECIPE, STAR_RECIPE, make_kernel,
};
use gilo_report::{HtmlPage, write_json};
use indicatif::ProgressBar;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use std::time::Instant;

const DISK_KERNEL: &[u8] = include_bytes!("../data/poisson_disk_kernel.safetensors");
const STAR_KERNEL: &[u8] = include_bytes!("../data/poisson_star_kernel.safetensors");
const OCCLUDER_KERNEL: &[u8] = include_bytes!("../data/poisson_occluder_kernel.safetensors");
const OPEN_CURVE_KERNEL: &[u8] = include_bytes!("../data/poisson_open-curve_kernel.safetensors");
const OCTOPUS_KERNEL: &[u8] = include_bytes!("../data/poisson_octopus_kernel.safetensors");

/// The built-in domains of the demo, their shipped kernels and the recipes that made them.
pub(crate) const DOMAINS: [(&str, &[u8], KernelRecipe); 5] = [
    ("disk", DISK_KERNEL, DISK_RECIPE),
    ("star", STAR_KERNEL, STAR_RECIPE),
    ("occluder", OCCLUDER_KERNEL, COMPLEX_RECIPE),
    ("open-curve", OPEN_CURVE_KERNEL, OPEN_CURVE_RECIPE),
    ("octopus", OCTOPUS_KERNEL, OCTOPUS_RECIPE),
];

/// Options of `gilo poisson demo`.
#[derive(Args)]
pub struct PoissonDemoArgs {
    /// Output folder (report.html, report.json, images).
    #[arg(long, default_value = "gilo-poisson-demo")]
    out: PathBuf,
    /// Recompute the WoS references and refit every kernel instead of using the shipped ones
    /// (the shipped ones were made this way: about 20 minutes for the disk, 12 for the star, 4–12
    /// for the occluder and the open curve, and up to 16 for the octopus here).
    #[arg(long)]
    refit: bool,
    /// Image sides of the accuracy and exact-solution checks, comma-separated; the first is also
    /// the culling ablation's.
    #[arg(long, value_delimiter = ',', default_value = "128,256")]
    sizes: Vec<u32>,
    /// Walks per pixel of the WoS reference solves (every domain but the disk), one per size or
    /// one for all, comma-separated; one set of walks serves every boundary case of a size. At
    /// the defaults the accuracy step takes about an hour on 2 cores (the square's domains most
    /// of it); `--sizes 128 --reference-walks 4096` takes about 10 minutes.
    #[arg(long, value_delimiter = ',', default_value = "16384")]
    reference_walks: Vec<u32>,
    /// Which pixels each size's reference runs on, one per size or one for all: every k-th in
    /// flat order (a sheared lattice at widths k does not divide), errors taken over those; 1 for
    /// all. Default: every pixel at the first size, and at a larger one the smallest k ≥ (size /
    /// first)² that does not divide it (5 at 256² after 128²: the walks per pixel of 128² in 0.8×
    /// its time).
    #[arg(long, value_delimiter = ',')]
    reference_strides: Vec<u32>,
    /// Image sides of the solve-time table.
    #[arg(long, value_delimiter = ',', default_value = "128,512")]
    timing_sizes: Vec<u32>,
    /// The steps to run, comma-separated, of accuracy, spikes, harmonic, culling, timings and
    /// baselines (default: all; they run once each, in that order).
    #[arg(long, value_delimiter = ',', value_parser = parse_step)]
    steps: Vec<Step>,
    /// The domains to run, comma-separated, of disk, star, occluder, open-curve and octopus
    /// (default: all).
    #[arg(long, value_delimiter = ',', value_parser = parse_domain)]
    domains: Vec<String>,
}

fn parse_domain(name: &str) -> Result<String, String> {
    match DOMAINS.iter().find(|(n, _, _)| *n == name) {
        Some((n, _, _)) => Ok(n.to_string()),
        None => Err(format!("no demo domain {name:?}; the domains are {}", DOMAINS.map(|(n, _, _)| n).join(", "))),
    }
}

fn parse_step(key: &str) -> Result<Step, String> {
    Step::from_key(key).ok_or_else(|| format!("no step {key:?}; the steps are {}", Step::ALL.map(Step::key).join(", ")))
}

/// The shipped kernel of a demo domain (`bytes`), or a refitted one written into `out`.
pub(crate) fn kernel(
    name: &str,
    bytes: &[u8],
    recipe: Option<&KernelRecipe>,
    out: &Path,
) -> Result<Mixture, GiloError> {
    match recipe {
        None => crate::demo::embedded(&format!("{name}_kernel.safetensors"), bytes),
        Some(recipe) => {
            let (kernel, _) = make_kernel(&Domain::builtin(name)?, recipe, &mut |_| {})?;
            gilo_core::io::write_mixture(&out.join(format!("{name}_kernel.safetensors")), &kernel)?;
            Ok(kernel)
        }
    }
}

/// Runs the demo.
pub fn run(a: PoissonDemoArgs) -> Result<(), GiloError> {
    let start = Instant::now();
    std::fs::create_dir_all(&a.out).map_err(|e| GiloError::Io(e).in_file(&a.out))?;
    let config = DemoConfig {
        sizes: a.sizes.clone(),
        reference_walks: a.reference_walks.clone(),
        reference_strides: a.reference_strides.clone(),
        timing_sizes: a.timing_sizes.clone(),
        steps: if a.steps.is_empty() {
            Step::ALL.to_vec()
        } else {
            Step::ALL.into_iter().filter(|s| a.steps.contains(s)).collect()
        },
        ..DemoConfig::default()
    };
    let mut page = HtmlPage::new("gilo poisson demo");
    page.paragraph(&format!(
        "Kernels: {}. Errors are relative L2 against the closed form (disk), a WoS reference (other domains) \
         or exact harmonic functions (every domain, no reference noise).",
        if a.refit {
            "refitted in this run"
        } else {
            "shipped in the repository (gilo poisson demo --refit remakes them)"
        }
    ));
    let mut report = serde_json::Map::new();
    let domains: Vec<_> = DOMAINS
        .into_iter()
        .filter(|(name, _, _)| a.domains.is_empty() || a.domains.iter().any(|d| d == name))
        .collect();
    let bar = ProgressBar::new((domains.len() * config.steps.len()) as u64);
    for (name, bytes, recipe) in domains {
        bar.set_message(format!("{name}: kernel"));
        let kernel = kernel(name, bytes, a.refit.then_some(&recipe), &a.out)?;
        let run = DomainRun::new(name, kernel, &config, &a.out)?;
        let section = run.run(&mut page, &mut |step: Step| {
            bar.set_message(format!("{name}: {}", step.key()));
            bar.inc(1);
        })?;
        report.insert(name.into(), Value::Object(section));
    }
    bar.finish_and_clear();
    let seconds = start.elapsed().as_secs_f64();
    report.insert("seconds".into(), json!(seconds));
    page.paragraph(&format!("Total time {seconds:.0} s."));
    write_json(&a.out.join("report.json"), &Value::Object(report))?;
    page.write(&a.out.join("report.html"))?;
    println!("{}", json!({"report": a.out.join("report.html").display().to_string(), "seconds": seconds}));
    Ok(())
}
