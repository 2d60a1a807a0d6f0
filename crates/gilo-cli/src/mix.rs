//! `gilo mix ...`: the closed-form algebra of gilo-core on mixture files.

use crate::args::{load, load_json, name, parse_list};
use clap::{Args, Subcommand};
use gilo_core::io::{MixtureWriter, write_mixture};
use gilo_core::ops::{self, StreamOptions};
use gilo_core::{CullPolicy, GiloError, Mixture};
use serde_json::{Value, json};
use std::path::PathBuf;

/// The `gilo mix` subcommands.
#[derive(Subcommand)]
pub enum MixCommand {
    /// Evaluates a mixture at points: prints one array of C values per point.
    Eval {
        /// Mixture file (.json or .safetensors).
        mix: PathBuf,
        /// JSON array of points, each an array of `dim` numbers.
        #[arg(long)]
        points: PathBuf,
    },
    /// Applies a kernel to an input mixture: u(x) = ∫ K(x,y) g(y) dy (MATH.md §2).
    Apply {
        /// Kernel file (a mixture with out_dim).
        kernel: PathBuf,
        /// Input mixture over the kernel's input coordinates.
        input: PathBuf,
        /// Output mixture file.
        #[arg(short, long)]
        output: PathBuf,
        #[command(flatten)]
        cull: CullArgs,
    },
    /// Composes two kernels: K12(x,z) = ∫ K1(x,y) K2(y,z) dy (MATH.md §5).
    Compose {
        /// First kernel K1(x, y).
        k1: PathBuf,
        /// Second kernel K2(y, z).
        k2: PathBuf,
        /// Output kernel file.
        #[arg(short, long)]
        output: PathBuf,
        #[command(flatten)]
        cull: CullArgs,
    },
    /// Slices a kernel at input y = v (MATH.md §3).
    Condition {
        /// Kernel file.
        kernel: PathBuf,
        /// The input coordinates, comma-separated.
        #[arg(long, allow_hyphen_values = true)]
        at: String,
        /// Output mixture file.
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Keeps the listed coordinates and integrates out the rest (MATH.md §4).
    Marginal {
        /// Mixture file.
        mix: PathBuf,
        /// Coordinates to keep, comma-separated, in the output's order.
        #[arg(long)]
        keep: String,
        /// Output mixture file.
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Prints ∫ A·B as a JSON array of C numbers.
    Integrate {
        /// First mixture.
        a: PathBuf,
        /// Second mixture, same dim.
        b: PathBuf,
    },
    /// Splats a 2D mixture into an EXR or PNG image (gilo-raster).
    Render(crate::render::RenderArgs),
    /// Prints a summary of a mixture file.
    Info {
        /// Mixture file.
        mix: PathBuf,
    },
}

/// Culling options shared by apply and compose.
#[derive(Args, Clone, Copy)]
pub struct CullArgs {
    /// Drop every pair whose exact |mass| ≤ EPS; the dropped-mass bound goes in meta.cull.
    #[arg(long, value_name = "EPS", allow_hyphen_values = true)]
    cull_mass: Option<f64>,
    /// Drop pairs whose K-σ boxes do not overlap (the paper's 3σ test with K = 3).
    #[arg(long, value_name = "K", allow_hyphen_values = true)]
    cull_sigma: Option<f64>,
}

impl CullArgs {
    /// The policy these flags ask for, checked.
    pub fn policy(self) -> Result<CullPolicy, GiloError> {
        let p = CullPolicy { mass_eps: self.cull_mass, sigma_k: self.cull_sigma };
        p.check()?;
        Ok(p)
    }
}

fn print_json(v: &Value) {
    println!("{v}");
}

/// Streams a pairwise result into `output`, with provenance and culling statistics in meta.
fn stream_to_file(
    output: &std::path::Path,
    shape: (usize, Option<usize>, usize),
    provenance: Value,
    policy: &CullPolicy,
    run: impl FnOnce(&mut dyn FnMut(Mixture) -> gilo_core::Result<()>) -> gilo_core::Result<gilo_core::CullStats>,
) -> Result<(), GiloError> {
    let mut writer = MixtureWriter::create(output, shape.0, shape.1, shape.2)?;
    let stats = run(&mut |chunk| writer.push(&chunk))?;
    let mut meta = serde_json::Map::new();
    meta.insert("provenance".into(), provenance);
    meta.insert("cull".into(), stats.to_json(policy));
    writer.finish(&meta)?;
    tracing::info!(
        peak_rss_mib = crate::args::peak_rss_mib(),
        pairs_total = stats.pairs_total,
        pairs_evaluated = stats.pairs_evaluated,
        pairs_kept = stats.pairs_kept,
        dropped_mass_bound = ?stats.dropped_mass_bound,
        "wrote {}",
        output.display()
    );
    Ok(())
}

/// Runs one `gilo mix` subcommand.
pub fn run(cmd: MixCommand) -> Result<(), GiloError> {
    match cmd {
        MixCommand::Render(a) => crate::render::run(a)?,
        MixCommand::Eval { mix, points } => {
            let m = load(&mix)?;
            let pts = load_json(&points)?;
            let pts = pts
                .as_array()
                .ok_or_else(|| GiloError::Format("must be a JSON array of points".into()).in_file(&points))?;
            let ev = m.evaluator().map_err(|e| e.in_file(&mix))?;
            let mut out = Vec::with_capacity(pts.len());
            let mut vals = vec![0.0; m.channels()];
            for (i, p) in pts.iter().enumerate() {
                let coords: Option<Vec<f64>> = p.as_array().map(|a| a.iter().filter_map(Value::as_f64).collect());
                let coords =
                    coords.filter(|c| c.len() == m.dim() && c.iter().all(|v| v.is_finite())).ok_or_else(|| {
                        GiloError::Format(format!("point {i} must be an array of {} finite numbers", m.dim()))
                            .in_file(&points)
                    })?;
                ev.eval_into(&coords, &mut vals)?;
                out.push(json!(vals));
            }
            print_json(&Value::Array(out));
        }
        MixCommand::Apply { kernel, input, output, cull } => {
            let policy = cull.policy()?;
            let (k, g) = (load(&kernel)?, load(&input)?);
            let (nx, ny) = k.kernel_split("the kernel").map_err(|e| e.in_file(&kernel))?;
            if g.dim() != ny {
                return Err(GiloError::Dimension(format!(
                    "dim {} but the kernel takes {ny} input coordinates",
                    g.dim()
                ))
                .in_file(&input));
            }
            let channels = gilo_core::mixture::broadcast_channels(k.channels(), g.channels())?;
            let prov = ops::provenance("apply", &[&name(&kernel), &name(&input)]);
            stream_to_file(&output, (nx, None, channels), prov, &policy, |sink| {
                ops::apply_stream(&k, &g, &policy, StreamOptions::default(), sink)
            })?;
        }
        MixCommand::Compose { k1, k2, output, cull } => {
            let policy = cull.policy()?;
            let (a, b) = (load(&k1)?, load(&k2)?);
            let (nx, _) = a.kernel_split("K1").map_err(|e| e.in_file(&k1))?;
            let (_, nz) = b.kernel_split("K2").map_err(|e| e.in_file(&k2))?;
            let channels = gilo_core::mixture::broadcast_channels(a.channels(), b.channels())?;
            if nx + nz > gilo_core::linalg::MAX_DIM {
                return Err(GiloError::Dimension(format!("K12 would have dim {} > 8", nx + nz)));
            }
            let prov = ops::provenance("compose", &[&name(&k1), &name(&k2)]);
            stream_to_file(&output, (nx + nz, Some(nx), channels), prov, &policy, |sink| {
                ops::compose_stream(&a, &b, &policy, StreamOptions::default(), sink)
            })?;
        }
        MixCommand::Condition { kernel, at, output } => {
            let k = load(&kernel)?;
            let y0: Vec<f64> = parse_list(&at, "--at")?;
            let mut slice = ops::condition(&k, &y0).map_err(|e| e.in_file(&kernel))?;
            slice.meta.insert("provenance".into(), json!({"operation": "condition", "input": name(&kernel), "at": y0}));
            write_mixture(&output, &slice)?;
        }
        MixCommand::Marginal { mix, keep, output } => {
            let m = load(&mix)?;
            let keep: Vec<usize> = parse_list(&keep, "--keep")?;
            let mut out = ops::marginal(&m, &keep).map_err(|e| e.in_file(&mix))?;
            out.meta.insert("provenance".into(), json!({"operation": "marginal", "input": name(&mix), "keep": keep}));
            write_mixture(&output, &out)?;
        }
        MixCommand::Integrate { a, b } => {
            let (ma, mb) = (load(&a)?, load(&b)?);
            print_json(&json!(ops::inner_product(&ma, &mb)?));
        }
        MixCommand::Info { mix } => {
            let m = load(&mix)?;
            print_json(&info(&m));
        }
    }
    Ok(())
}

/// A JSON summary of a mixture: shape, masses, covariance scale range and metadata.
pub fn info(m: &Mixture) -> Value {
    let d = m.dim();
    let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
    for lobe in m.lobes() {
        for k in 0..d {
            lo = lo.min(lobe.cov[k * d + k].sqrt());
            hi = hi.max(lobe.cov[k * d + k].sqrt());
        }
    }
    json!({
        "dim": d,
        "out_dim": m.out_dim(),
        "channels": m.channels(),
        "lobes": m.len(),
        "total_mass": m.total_mass(),
        "abs_mass": m.abs_mass(),
        "axis_sigma_range": if m.is_empty() { Value::Null } else { json!([lo, hi]) },
        "meta": m.meta,
    })
}
