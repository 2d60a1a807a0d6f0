//! `gilo demo`, the showcase: one run of every pipeline on the shipped data, written as
//! `report.html` (one section per pipeline, with images and plots) and `report.json`.
//!
//! * [`poisson`]: the disk and the star with the shipped kernels, against the closed form and a
//!   WoS reference: images, errors, solve times, the WoS time for equal error, speed against error;
//!   then all four shipped kernels (with the occluder and the slit) on exact harmonic solutions.
//! * [`prt`]: 4D transport kernels per lightmap chart on the built-in plane-occluders scene,
//!   relit in closed form against the exact transport, SH, Haar and 2D Gaussians; lightmaps.
//! * [`spectral`]: the fitted fluorescent material against its measured matrix: ΔE00 under
//!   several illuminants and a swatch image.
//! * [`algebra`]: apply (with and without culling) and compose on the embedded operator data,
//!   checking `K12[g] = K1[K2[g]]`.
//!
//! A pipeline adds its section as one more module with a `section` function.

mod algebra;
mod poisson;
mod prt;
mod spectral;

use clap::Args;
use gilo_core::{GiloError, Mixture};
use gilo_report::{HtmlPage, write_json};
use indicatif::ProgressBar;
use serde_json::{Map, Value, json};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Options of `gilo demo`.
#[derive(Args)]
pub struct DemoArgs {
    /// Output folder (report.html, report.json, images).
    #[arg(long, default_value = "gilo-demo")]
    out: PathBuf,
    /// Side of the Poisson images, pixels.
    #[arg(long, default_value_t = 96)]
    size: u32,
    /// Walks per pixel of the star's WoS reference.
    #[arg(long, default_value_t = 1024)]
    reference_walks: u32,
}

/// Reads embedded mixture data (JSON or safetensors, by the extension of `name`).
pub(crate) fn embedded(name: &str, bytes: &[u8]) -> Result<Mixture, GiloError> {
    // Parse through the same reader as files, so the embedded data is validated identically.
    let dir = std::env::temp_dir().join(format!("gilo-demo-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let path = dir.join(name);
    std::fs::write(&path, bytes)?;
    let m = gilo_core::io::read_mixture(&path);
    let _ = std::fs::remove_dir_all(&dir);
    m
}

/// A section of the page: its JSON key, what the progress bar shows, and how it is made.
type Section = (&'static str, &'static str, fn(&DemoArgs, &Path, &mut HtmlPage) -> Result<Value, GiloError>);

/// The sections, in page order.
const SECTIONS: [Section; 4] = [
    ("poisson", "Poisson: four domains", poisson::section),
    ("prt", "PRT: 4D kernels per chart", prt::section),
    ("spectral", "spectral: fluorescent material", spectral::section),
    ("algebra", "operator algebra", algebra::section),
];

/// Runs the demo and prints the path of the page.
pub fn run(a: DemoArgs) -> Result<(), GiloError> {
    let start = Instant::now();
    std::fs::create_dir_all(&a.out).map_err(|e| GiloError::Io(e).in_file(&a.out))?;
    let mut page = HtmlPage::new("gilo demo");
    page.paragraph(
        "Gaussian integral linear operators: each pipeline's operator is a Gaussian mixture, applied in closed \
         form. Every figure below was measured in this run on this machine, with the kernels and materials shipped \
         in the repository.",
    );
    let bar = ProgressBar::new(SECTIONS.len() as u64);
    let mut report = Map::new();
    for (key, what, section) in SECTIONS {
        bar.set_message(what);
        tracing::info!(section = key, "demo section");
        report.insert(key.into(), section(&a, &a.out, &mut page)?);
        bar.inc(1);
    }
    bar.finish_and_clear();
    let seconds = start.elapsed().as_secs_f64();
    report.insert("seconds".into(), json!(seconds));
    page.paragraph(&format!("The whole demo took {seconds:.1} s."));
    let html = a.out.join("report.html");
    write_json(&a.out.join("report.json"), &Value::Object(report))?;
    page.write(&html)?;
    println!("{}", json!({"report": html.display().to_string(), "seconds": seconds}));
    Ok(())
}
