//! The operator-algebra section: apply the embedded kernel to the embedded boundary input (with
//! and without culling), compose it with a second operator, and check `K12[g] = K1[K2[g]]` at
//! probe points. The results are written beside the page as mixture files.

use super::{DemoArgs, embedded};
use gilo_core::io::write_mixture;
use gilo_core::{CullPolicy, GiloError, ops};
use gilo_report::HtmlPage;
use serde_json::{Value, json};
use std::path::Path;

const KERNEL: &str = include_str!("../../data/demo_kernel.json");
const INPUT: &str = include_str!("../../data/demo_input.json");
const BLUR: &str = include_str!("../../data/demo_blur.json");

/// Runs the checks and adds their section.
pub(super) fn section(_: &DemoArgs, out: &Path, page: &mut HtmlPage) -> Result<Value, GiloError> {
    let (kernel, input, blur) = (
        embedded("kernel.json", KERNEL.as_bytes())?,
        embedded("input.json", INPUT.as_bytes())?,
        embedded("blur.json", BLUR.as_bytes())?,
    );
    let (u, full) = ops::apply(&kernel, &input, &CullPolicy::NONE)?;
    let policy = CullPolicy { mass_eps: Some(1e-6), sigma_k: None };
    let (u_culled, culled) = ops::apply(&kernel, &input, &policy)?;
    let (k12, _) = ops::compose(&kernel, &blur, &CullPolicy::NONE)?;
    let blurred = ops::apply(&blur, &input, &CullPolicy::NONE)?.0;
    let sequential = ops::apply(&kernel, &blurred, &CullPolicy::NONE)?.0;
    let composed = ops::apply(&k12, &input, &CullPolicy::NONE)?.0;
    let mut max_diff = 0.0f64;
    for k in 0..16 {
        let t = std::f64::consts::TAU * k as f64 / 16.0;
        let p = [0.8 * t.cos(), 0.8 * t.sin()];
        max_diff = max_diff.max((sequential.eval(&p)?[0] - composed.eval(&p)?[0]).abs());
    }
    let mut files = Vec::new();
    for (name, m) in [("u.json", &u), ("u_culled.json", &u_culled), ("k12.safetensors", &k12)] {
        write_mixture(&out.join(name), m)?;
        files.push(name);
    }
    page.heading("Operator algebra on the embedded data");
    page.paragraph(
        "The embedded kernel K1 applied to the embedded input g in closed form, with and without mass culling, \
         and composed with a blur K2: applying K12 = K1∘K2 must equal applying K2 then K1.",
    );
    page.key_values(&[
        ("lobes: kernel / input / output".into(), format!("{} / {} / {}", kernel.len(), input.len(), u.len())),
        ("output lobes with mass culling 1e-6".into(), u_culled.len().to_string()),
        ("output mass".into(), format!("{:.6?}", u.total_mass())),
        ("max |K12[g] − K1[K2[g]]| at 16 probes".into(), format!("{max_diff:.1e}")),
        ("files".into(), files.join(", ")),
    ]);
    Ok(json!({
        "kernel_lobes": kernel.len(),
        "input_lobes": input.len(),
        "output_lobes": u.len(),
        "culled_output_lobes": u_culled.len(),
        "cull_stats": culled.to_json(&policy),
        "uncull_pairs": full.pairs_total,
        "output_mass": u.total_mass(),
        "composed_vs_sequential_max_abs_diff": max_diff,
        "files": files,
    }))
}
