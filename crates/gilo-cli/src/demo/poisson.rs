//! The Poisson section: the shipped disk and star kernels on boundary values they were not
//! fitted to, against the closed form (disk) and a WoS reference (star), with WoS itself timed
//! at 1, 4 and 16 walks per pixel in the same run; then every shipped kernel (disk, star,
//! occluder, open curve, octopus) on exact harmonic solutions, which need no reference solve.

use super::DemoArgs;
use crate::poisson_demo::{DOMAINS, kernel};
use gilo_core::GiloError;
use gilo_poisson::demo::{CaseResult, DemoConfig, DomainRun, Step};
use gilo_report::HtmlPage;
use serde_json::{Map, Value};
use std::path::Path;

/// `lo – hi` of `values` with `fmt`.
fn range(values: impl Iterator<Item = f64>, fmt: impl Fn(f64) -> String) -> String {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    if lo == hi { fmt(lo) } else { format!("{} – {}", fmt(lo), fmt(hi)) }
}

/// The domains whose unseen boundary values are checked against a reference solve (the others
/// get the exact harmonic solutions only, which keeps the section short).
const REFERENCE_DOMAINS: [&str; 2] = ["disk", "star"];

/// Solves every domain and adds the section.
pub(super) fn section(a: &DemoArgs, out: &Path, page: &mut HtmlPage) -> Result<Value, GiloError> {
    let config = DemoConfig {
        sizes: vec![a.size],
        reference_walks: vec![a.reference_walks],
        reference_strides: vec![1],
        wos_walks: vec![1, 4, 16],
        timing_sizes: Vec::new(),
        steps: vec![Step::Accuracy, Step::Harmonic],
    };
    let mut runs: Vec<(DomainRun, Vec<CaseResult>)> = Vec::new();
    let mut exact_only: Vec<DomainRun> = Vec::new();
    for (name, bytes, _) in DOMAINS {
        let run = DomainRun::new(name, kernel(name, bytes, None, out)?, &config, out)?;
        if REFERENCE_DOMAINS.contains(&name) {
            let cases = run.accuracy()?;
            runs.push((run, cases));
        } else {
            exact_only.push(run);
        }
    }
    page.heading(
        "Poisson: Dirichlet problems on a disk, a star, an occluder, a slit and an octopus (paper §5.1, Fig. 10)",
    );
    page.paragraph(&format!(
        "A 3D Gaussian mixture K(x, z) is the Poisson kernel of the domain; u = K[g] for boundary values g (1D \
         mixtures over arc length) is one closed-form apply and a splat. The three boundary conditions were not \
         seen by the fit. References: the closed form on the disk, Walk on Spheres with {} walks per pixel on the \
         star (its own noise is listed). WoS time for our error extrapolates err ∝ walks^-½ from the 16-walk run.",
        a.reference_walks
    ));
    let rows: Vec<Vec<String>> = runs
        .iter()
        .map(|(run, cases)| {
            let pct = |x: f64| format!("{:.2}%", 100.0 * x);
            vec![
                format!("{} ({} lobes)", run.name(), run.kernel_lobes()),
                range(cases.iter().map(|c| c.rel_l2), pct),
                range(cases.iter().map(|c| c.solve_seconds), |t| format!("{:.1} ms", 1e3 * t)),
                range(cases.iter().map(|c| c.wos_seconds_for_equal_error), |t| format!("{t:.1} s")),
                range(cases.iter().map(|c| c.equal_error_time_ratio), |r| format!("{r:.0}×")),
            ]
        })
        .collect();
    page.table(
        &["domain (kernel)", "our error (rel L2)", "our solve time", "WoS time for our error", "WoS / ours"],
        &rows,
    );
    let mut report = Map::new();
    for (run, cases) in &runs {
        run.accuracy_section(cases, page);
        report.insert(run.name().into(), serde_json::to_value(cases).map_err(|e| GiloError::Format(e.to_string()))?);
    }
    let mut harmonic = Map::new();
    for run in runs.iter().map(|(run, _)| run).chain(&exact_only) {
        harmonic.insert(run.name().into(), run.step(Step::Harmonic, page)?);
    }
    report.insert("harmonic".into(), Value::Object(harmonic));
    Ok(Value::Object(report))
}
