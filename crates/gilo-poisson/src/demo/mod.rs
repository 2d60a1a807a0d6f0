//! The Poisson experiment behind `gilo poisson demo` and the Poisson section of `gilo demo`:
//! the shipped (or refitted) kernel of a built-in domain against independent references,
//! written as sections of an [`HtmlPage`] plus JSON values.
//!
//! Per domain, the [`Step`]s are:
//! * [`Step::Accuracy`]: boundary values the fit never saw, at each configured size, against the
//!   closed form on the disk or a high-walk-count WoS solve elsewhere (whose own noise is reported
//!   beside the error; one set of walks serves every case of a size); WoS at the configured walk
//!   counts for speed against error, and the WoS time to reach our error (extrapolated as
//!   `err ∝ walks^-½` from the largest run, the reference noise removed in quadrature) over our
//!   solve's (by a solver made once per size; its setup is reported apart). Images: ours, WoS at
//!   the fewest walks, the reference, both error maps.
//! * [`Step::Spikes`] (disk only): narrow spikes at the axes and across the wrap, at the first
//!   size and twice it, against the closed form.
//! * [`Step::Harmonic`]: exact harmonic solutions (x² − y², Re (x+iy)³, eˣ cos y) at each size,
//!   noise-free, with the worst pixel beside the rel L2.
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
use gilo_core::io::Shard;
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
    /// Image sides of the accuracy and exact-solution steps, pixels; the first is also the
    /// culling ablation's and, with twice it, the disk's spikes'. At least one.
    pub sizes: Vec<u32>,
    /// Walks per pixel of the WoS references (domains without a closed form): one per size of
    /// [`Self::sizes`], or one for every size; the baselines' 64² reference takes the first.
    pub reference_walks: Vec<u32>,
    /// Which pixels a WoS reference runs on, one per size or one for all: stride `k` runs every
    /// k-th pixel in flat order (a sheared lattice where k does not divide the width), and the
    /// errors of that size are taken over those pixels; 1 runs all. The same walks per pixel on
    /// a k-th of the pixels cost a k-th of the time, so a large size can have a reference as
    /// quiet as a small one's. Empty: [`auto_stride`] for each size.
    pub reference_strides: Vec<u32>,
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
            sizes: vec![128, 256],
            reference_walks: vec![16384],
            reference_strides: Vec::new(),
            wos_walks: vec![1, 4, 16, 64, 256],
            timing_sizes: vec![128, 512],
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
        if config.sizes.is_empty() {
            return Err(GiloError::InvalidArgument("the demo needs at least one image size".into()));
        }
        for (what, list, may_be_empty) in
            [("walk count", &config.reference_walks, false), ("stride", &config.reference_strides, true)]
        {
            let fits = list.len() == 1 || list.len() == config.sizes.len() || (may_be_empty && list.is_empty());
            if !fits || list.contains(&0) {
                return Err(GiloError::InvalidArgument(format!(
                    "the demo needs one reference {what} (at least 1) for every size, or one for all; got {list:?} \
                     for the sizes {:?}",
                    config.sizes
                )));
            }
        }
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

    /// The first of the configured sizes.
    fn first_size(&self) -> u32 {
        self.config.sizes[0]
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

    /// The pixels errors are taken over at `size`: those of [`Self::mask`] that its reference
    /// runs on (every [`Self::reference_stride`]-th; all for the closed form).
    fn error_mask(&self, size: u32) -> Result<Vec<bool>> {
        let stride = if self.is_disk() { 1 } else { self.reference_stride(size) as usize };
        Ok(self.mask(size)?.into_iter().enumerate().map(|(p, m)| m && p % stride == 0).collect())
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

    /// The boundary values of each case on the domain's spans.
    fn case_values(&self, cases: &[(&str, Mixture)]) -> Result<Vec<SpanValues>> {
        let spans = self.domain.z_spans();
        cases.iter().map(|(_, g)| SpanValues::new(g, &spans)).collect()
    }

    /// The reference solutions for boundary functions `gs`: the closed form on the disk, else
    /// one WoS run for all of them ([`wos::solve_many_with`]).
    fn references<F: Fn(f64) -> f64 + Sync>(&self, gs: &[F], size: u32, mask: &[bool]) -> Result<Vec<Reference>> {
        if self.is_disk() {
            return gs
                .iter()
                .map(|f| {
                    let start = std::time::Instant::now();
                    let image = disk::closed_form_image(f, size, size)?;
                    Ok(Reference { image, noise: 0.0, seconds: start.elapsed().as_secs_f64() })
                })
                .collect();
        }
        let options = WosOptions::accurate(&self.domain);
        let (walks, stride) = (self.reference_walks(size), Shard::new(0, self.reference_stride(size))?);
        let runs = wos::solve_many_on(&self.domain, gs, size, size, stride, walks, 7, &options)?;
        runs.into_iter()
            .map(|s| {
                let noise = metrics::norm_ratio(&s.std_error, &s.image, Some(mask))?;
                Ok(Reference { image: s.image, noise, seconds: s.stats.seconds })
            })
            .collect()
    }

    /// The reference's walks per pixel at `size`: its entry of [`DemoConfig::reference_walks`],
    /// and the first for a size not configured.
    fn reference_walks(&self, size: u32) -> u32 {
        self.per_size(&self.config.reference_walks, size)
    }

    /// The reference's pixel stride at `size`, as [`Self::reference_walks`] is found, or by
    /// [`auto_stride`] when none is configured.
    fn reference_stride(&self, size: u32) -> u32 {
        match self.config.reference_strides.as_slice() {
            [] => auto_stride(self.first_size(), size),
            strides => self.per_size(strides, size),
        }
    }

    /// The entry of a per-size list (one per size, or one for all) for `size`; the first for a
    /// size not configured.
    fn per_size(&self, list: &[u32], size: u32) -> u32 {
        let k = self.config.sizes.iter().position(|&s| s == size).unwrap_or(0);
        list[k.min(list.len() - 1)]
    }

    /// A label for the reference at `size` in captions.
    fn reference_label(&self, size: u32) -> String {
        if self.is_disk() {
            "closed form".into()
        } else {
            let stride = match self.reference_stride(size) {
                1 => String::new(),
                k => format!(", every {k}th pixel"),
            };
            format!("WoS {} walks{stride}, ε = 1e-4 of the diagonal", self.reference_walks(size))
        }
    }
}

/// The default reference stride at `size`² when the first size is `first`²: every pixel at
/// `first` or below; above it the smallest `k ≥ (size/first)²` that does not divide `size`, so
/// the reference costs no more than the first size's and its lattice is sheared rather than a
/// set of columns (256² after 128²: every 5th pixel).
///
/// ```
/// use gilo_poisson::demo::auto_stride;
/// assert_eq!([auto_stride(128, 128), auto_stride(128, 256), auto_stride(40, 80), auto_stride(128, 64)], [1, 5, 6, 1]);
/// assert_eq!([auto_stride(100, 300), auto_stride(100, 200)], [9, 6]); // 4 and 5 divide 200
/// ```
pub fn auto_stride(first: u32, size: u32) -> u32 {
    if size <= first {
        return 1;
    }
    let mut k = (f64::from(size) / f64::from(first)).powi(2).ceil() as u32;
    while size.is_multiple_of(k) {
        k += 1;
    }
    k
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
