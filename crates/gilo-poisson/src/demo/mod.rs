//! The Poisson experiment behind `gilo poisson demo` and the Poisson section of `gilo demo`:
//! the shipped (or refitted) kernel of a built-in domain against independent references,
//! written as sections of an [`HtmlPage`] plus JSON values.
//!
//! Per domain, the [`Step`]s are:
//! * [`Step::Accuracy`]: boundary values the fit never saw, against the closed form on the disk
//!   or a high-walk-count WoS solve elsewhere (whose own noise is reported beside the error); WoS
//!   at the configured walk counts for speed against error, and the WoS time to reach our error
//!   (extrapolated as `err ∝ walks^-½` from the largest run, the reference noise removed in
//!   quadrature) over our solve's (by a solver made once per size; its setup is reported apart). Images: ours, WoS at the fewest walks, the reference, both error maps.
//! * [`Step::Spikes`] (disk only): narrow spikes at the axes and across the wrap, at the demo
//!   size and twice it, against the closed form.
//! * [`Step::Harmonic`]: exact harmonic solutions (x² − y², Re (x+iy)³, eˣ cos y), noise-free,
//!   with the worst pixel beside the rel L2.
//! * [`Step::Culling`]: the culling and rasteriser-budget ablation for 500 input lobes.
//! * [`Step::Timings`]: solve times for 1/10/100/500 input lobes on the CPU and wgpu.
//! * [`Step::Baselines`]: the fixed-basis baselines at the kernel's float count.
//!
//! Errors are relative L2 over the interior pixels (and r ≤ 0.95 on the disk).

mod ablation;
mod accuracy;
mod baselines;
mod harmonic;

pub use accuracy::{CaseResult, WosPoint};

use crate::boundary::SpanValues;
use crate::solve::{Solution, SolveSettings, Solver};
use crate::{Domain, WosOptions, disk, wos};
use gilo_core::synthetic::Rng;
use gilo_core::{GiloError, Mixture, Result};
use gilo_image::{Image, metrics};
use gilo_report::HtmlPage;
use serde_json::{Map, Value};
use std::path::{Path, PathBuf};

/// One measurement of the demo.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Step {
    /// Accuracy on unseen boundary values, WoS speed against error, images.
    Accuracy,
    /// Narrow spikes against the closed form (disk only; skipped elsewhere).
    Spikes,
    /// Exact harmonic solutions, noise-free references on any domain.
    Harmonic,
    /// The culling ablation for 500 input lobes.
    Culling,
    /// Solve times for 1/10/100/500 input lobes at the timing sizes.
    Timings,
    /// The equal-float fixed-basis baselines.
    Baselines,
}

impl Step {
    /// Every step, in the order of the full report.
    pub const ALL: [Step; 6] =
        [Step::Accuracy, Step::Spikes, Step::Harmonic, Step::Culling, Step::Timings, Step::Baselines];

    /// The step whose [`key`](Self::key) is `key`.
    pub fn from_key(key: &str) -> Option<Step> {
        Step::ALL.into_iter().find(|s| s.key() == key)
    }

    /// The step's key in the JSON report.
    pub fn key(self) -> &'static str {
        match self {
            Step::Accuracy => "accuracy",
            Step::Spikes => "spikes",
            Step::Harmonic => "harmonic",
            Step::Culling => "culling",
            Step::Timings => "timings",
            Step::Baselines => "baselines",
        }
    }
}

/// What the demo measures and at which sizes.
#[derive(Debug, Clone, PartialEq)]
pub struct DemoConfig {
    /// Side of the accuracy images, pixels.
    pub size: u32,
    /// Walks per pixel of the WoS reference (domains without a closed form).
    pub reference_walks: u32,
    /// Walks per pixel of the WoS runs for speed against error, ascending.
    pub wos_walks: Vec<u32>,
    /// Image sides of the solve-time table.
    pub timing_sizes: Vec<u32>,
    /// The steps to run.
    pub steps: Vec<Step>,
}

impl Default for DemoConfig {
    /// The full report of `gilo poisson demo`.
    fn default() -> Self {
        Self {
            size: 128,
            reference_walks: 4096,
            wos_walks: vec![1, 4, 16, 64, 256],
            timing_sizes: vec![256, 1024],
            steps: Step::ALL.to_vec(),
        }
    }
}

/// The demo on one domain: its kernel, where its images go, and the page it writes to.
pub struct DomainRun<'a> {
    name: String,
    domain: Domain,
    kernel: Mixture,
    config: &'a DemoConfig,
    /// Folder of the page; images go to `root/<name>/`.
    root: PathBuf,
}

impl<'a> DomainRun<'a> {
    /// A run of `kernel` on the built-in domain `name`, writing images under `root/name/`.
    /// Fails when the kernel was fitted for another domain.
    pub fn new(name: &str, kernel: Mixture, config: &'a DemoConfig, root: &Path) -> Result<Self> {
        let domain = Domain::builtin(name)?;
        if crate::kernel::kernel_domain(&kernel)?.bbox() != domain.bbox() {
            return Err(GiloError::Format(format!("the {name} kernel was fitted for another domain")));
        }
        let dir = root.join(name);
        std::fs::create_dir_all(&dir).map_err(|e| GiloError::Io(e).in_file(&dir))?;
        Ok(Self { name: name.to_string(), domain, kernel, config, root: root.to_path_buf() })
    }

    /// Name of the domain.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Lobes of the kernel.
    pub fn kernel_lobes(&self) -> usize {
        self.kernel.len()
    }

    /// Runs every configured step in order under a section heading named after the domain,
    /// calling `on_step` before each, and returns the JSON report of the domain (`kernel_lobes`
    /// and one value per step).
    pub fn run(&self, page: &mut HtmlPage, on_step: &mut dyn FnMut(Step)) -> Result<Map<String, Value>> {
        page.heading(&format!("{} ({} kernel lobes)", self.name, self.kernel.len()));
        let mut report = Map::new();
        report.insert("kernel_lobes".into(), Value::from(self.kernel.len()));
        for &step in &self.config.steps {
            on_step(step);
            report.insert(step.key().into(), self.step(step, page)?);
        }
        Ok(report)
    }

    /// Runs one step, adds its section to `page` and returns its JSON value (`null` for a step
    /// that does not apply to this domain).
    pub fn step(&self, step: Step, page: &mut HtmlPage) -> Result<Value> {
        match step {
            Step::Accuracy => {
                let cases = self.accuracy()?;
                self.accuracy_section(&cases, page);
                serde_json::to_value(&cases).map_err(|e| GiloError::Format(e.to_string()))
            }
            Step::Spikes if self.is_disk() => self.spikes(page),
            Step::Spikes => Ok(Value::Null),
            Step::Harmonic => self.harmonic(page),
            Step::Culling => self.culling(page),
            Step::Timings => self.timings(page),
            Step::Baselines => self.baselines(page),
        }
    }

    fn is_disk(&self) -> bool {
        self.name == "disk"
    }

    /// The closed-form solve of `g` at size² pixels.
    fn solve(&self, g: &Mixture, size: u32, settings: &SolveSettings) -> Result<Solution> {
        self.solver(size, settings)?.solve(g)
    }

    /// A solver at size² pixels, for repeated (timed) solves: its unit response is made once.
    fn solver(&self, size: u32, settings: &SolveSettings) -> Result<Solver<'_>> {
        Solver::new(&self.kernel, &self.domain, (size, size), settings)
    }

    /// Writes `image` as `<name>/<file>`, colour-mapped over `[lo, hi]`, and returns that path,
    /// relative to the page.
    fn write_image(&self, image: &Image, file: &str, [lo, hi]: [f32; 2]) -> Result<String> {
        let relative = format!("{}/{file}", self.name);
        image.write_png_range(&self.root.join(&relative), lo, hi)?;
        Ok(relative)
    }

    /// The evaluation mask: interior pixels, and on the disk r ≤ 0.95.
    fn mask(&self, size: u32) -> Result<Vec<bool>> {
        let interior = self.domain.interior(&self.domain.grid(size, size)?);
        if !self.is_disk() {
            return Ok(interior);
        }
        let within = disk::within(size, size, 0.95)?;
        Ok(interior.iter().zip(&within).map(|(a, b)| *a && *b).collect())
    }

    /// The reference solution for `g`: the closed form on the disk, else WoS.
    fn reference(&self, g: &Mixture, size: u32, mask: &[bool]) -> Result<Reference> {
        let values = SpanValues::new(g, &self.domain.z_spans())?;
        let f = |z: f64| values.eval(z);
        let start = std::time::Instant::now();
        if self.is_disk() {
            let image = disk::closed_form_image(&f, size, size)?;
            return Ok(Reference { image, noise: 0.0, seconds: start.elapsed().as_secs_f64() });
        }
        let options = WosOptions::accurate(&self.domain);
        let s = wos::solve_with(&self.domain, &f, size, size, self.config.reference_walks, 7, &options)?;
        let noise = metrics::norm_ratio(&s.std_error, &s.image, Some(mask))?;
        Ok(Reference { image: s.image, noise, seconds: s.stats.seconds })
    }

    /// A label for the reference in captions.
    fn reference_label(&self) -> String {
        if self.is_disk() {
            "closed form".into()
        } else {
            format!("WoS {} walks, ε = 1e-4 of the diagonal", self.config.reference_walks)
        }
    }
}

/// A reference solution, its own relative noise (0 for the closed form) and its time.
struct Reference {
    image: Image,
    noise: f64,
    seconds: f64,
}

/// `n` random narrow input lobes (the culling and timing input, and the `poisson_solve` bench's),
/// seeded: σ ∈ [0.004, 0.03], means uniform in z, weights in [−0.2, 1]·20/n.
pub fn random_input(n: usize, seed: u64) -> Result<Mixture> {
    let mut rng = Rng::new(seed);
    let mut g = Mixture::new(1, 1)?;
    for _ in 0..n {
        let s = rng.uniform(0.004, 0.03);
        g.push(&[rng.uniform(-0.2, 1.0) / n as f64 * 20.0], &[rng.uniform(0.0, 1.0)], &[s * s])?;
    }
    Ok(g)
}

/// A fraction as a percentage with two decimals.
fn pct(x: f64) -> String {
    format!("{:.2}%", 100.0 * x)
}
