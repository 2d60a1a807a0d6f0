//! `gilo demo`: the main job on the embedded default data. It applies the embedded kernel to the
//! embedded boundary input (with and without culling), composes it with a second operator,
//! checks `K12[g] = K1[K2[g]]` at probe points, and writes every result into `--out`.

use clap::Args;
use gilo_core::io::write_mixture;
use gilo_core::{CullPolicy, GiloError, Mixture, ops};
use serde_json::json;
use std::path::{Path, PathBuf};

const KERNEL: &str = include_str!("../data/demo_kernel.json");
const INPUT: &str = include_str!("../data/demo_input.json");
const BLUR: &str = include_str!("../data/demo_blur.json");

/// Options of `gilo demo`.
#[derive(Args)]
pub struct DemoArgs {
    /// Output folder.
    #[arg(long, default_value = "gilo-demo")]
    out: PathBuf,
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

fn write(out: &Path, name: &str, m: &Mixture) -> Result<PathBuf, GiloError> {
    let path = out.join(name);
    write_mixture(&path, m)?;
    Ok(path)
}

/// Runs the demo.
pub fn run(a: DemoArgs) -> Result<(), GiloError> {
    std::fs::create_dir_all(&a.out).map_err(|e| GiloError::Io(e).in_file(&a.out))?;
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
    let files = [
        write(&a.out, "u.json", &u)?,
        write(&a.out, "u_culled.json", &u_culled)?,
        write(&a.out, "k12.safetensors", &k12)?,
    ];
    let summary = json!({
        "kernel_lobes": kernel.len(),
        "input_lobes": input.len(),
        "output_lobes": u.len(),
        "culled_output_lobes": u_culled.len(),
        "cull_stats": culled.to_json(&policy),
        "uncull_pairs": full.pairs_total,
        "output_mass": u.total_mass(),
        "composed_vs_sequential_max_abs_diff": max_diff,
        "files": files.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
    });
    crate::args::write_json(&a.out.join("summary.json"), &summary)?;
    println!("{}", serde_json::to_string_pretty(&summary).unwrap_or_default());
    Ok(())
}
