//! `gilo spectral fit-spectrum|fit-material|colour|bias-table|spectra-table|render|compare|demo`: spectra and
//! fluorescent materials as Gaussian mixtures, their closed-form colours, and rendering
//! ([`crate::spectral_render`], [`crate::spectral_compare`]).

use clap::{Args, Subcommand};
use gilo_core::hybrid::HybridOperator;
use gilo_core::io::{read_hybrid, read_mixture, write_hybrid, write_mixture};
use gilo_core::{GiloError, Mixture};
use gilo_fit::curve::CurveBudget;
use gilo_report::write_json;
use gilo_spectral::bias::{BIAS_ILLUMINANTS, BiasRow, Illuminant, bias_rows, markdown};
use gilo_spectral::bispectral::Bispectral;
use gilo_spectral::colour::{EMBEDDED_ILLUMINANTS, cmf_table, embedded_illuminant};
use gilo_spectral::material_fit::{MaterialFitOptions, fit_material};
use gilo_spectral::measured::MeasuredOperator;
use gilo_spectral::reflected::{Method, closed_form_colour};
use gilo_spectral::spectrum_fit::{
    DEFAULT_CMF_LOBES, ILLUMINANT_BUDGET, WYMAN_2013_PARAMETERS, fit_cmf, fit_columns, rel_l2_on_samples, wyman_2013,
};
use gilo_spectral::table::Table;
use serde_json::json;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The `gilo spectral` subcommands.
#[derive(Subcommand)]
pub enum SpectralCommand {
    /// Fits a tabulated spectrum (CSV `lambda,value[,value..]`, 300–830 nm) with 1-d Gaussians;
    /// several value columns give one channel each.
    FitSpectrum(FitSpectrumArgs),
    /// Fits a measured fluorescent material (BFC-450, CSV `lambda_o,lambda_i,value`, or a rank-1
    /// model JSON) as a hybrid operator K_off + r·δ.
    FitMaterial(FitMaterialArgs),
    /// Prints the closed-form colour of light reflected k times by a material.
    Colour(ColourArgs),
    /// The colour bias table (the paper's Fig. 24): fitted materials and the equal-float
    /// piecewise-constant matrix against the measured matrices.
    BiasTable(BiasTableArgs),
    /// Fit error against lobe count: the CIE CMFs beside Wyman et al. 2013, and the embedded
    /// illuminants.
    SpectraTable(SpectraTableArgs),
    /// Renders a scene file with a spectral path tracer (fluorescent materials, NEE + MIS) and
    /// one estimator of the spectral integral: XYZ and linear-sRGB EXR and a PNG preview.
    Render(crate::spectral_render::RenderArgs),
    /// Renders a scene with every estimator under the same time budget against the dense
    /// reference: ΔE00 and relative MSE, error against time, time against depth (report.html).
    Compare(crate::spectral_compare::CompareArgs),
    /// Compares the estimators on both shipped scenes (direct light, GI at depth 4): report.html.
    Demo(crate::spectral_compare::DemoArgs),
}

/// `gilo spectral spectra-table` arguments.
#[derive(Args)]
pub struct SpectraTableArgs {
    /// Lobe counts per function to tabulate.
    #[arg(long, default_value = "1,2,3,4,6,8,12")]
    lobes: String,
}

/// `gilo spectral fit-spectrum` arguments.
#[derive(Args)]
pub struct FitSpectrumArgs {
    /// Input CSV.
    input: PathBuf,
    /// Lobes per column.
    #[arg(long, conflicts_with = "target_rel_l2", required_unless_present = "target_rel_l2")]
    gaussians: Option<usize>,
    /// Grow each column's fit until its relative L2 falls to this.
    #[arg(long)]
    target_rel_l2: Option<f64>,
    /// Lobe cap per column for --target-rel-l2.
    #[arg(long, default_value_t = 64)]
    max_gaussians: usize,
    /// Fit only this column (by header name).
    #[arg(long)]
    column: Option<String>,
    /// Output mixture (.json or .safetensors).
    #[arg(short, long)]
    output: PathBuf,
}

/// `gilo spectral fit-material` arguments.
#[derive(Args)]
pub struct FitMaterialArgs {
    /// Material file (.bfc, .csv or .json).
    input: PathBuf,
    /// Off-diagonal lobes (the reflectance keeps the default count).
    #[arg(long, conflicts_with = "max_floats")]
    gaussians: Option<usize>,
    /// Float budget, split between the reflectance and the off-diagonal (default 150).
    #[arg(long)]
    max_floats: Option<usize>,
    /// Iterations of the off-diagonal fit.
    #[arg(long, default_value_t = MaterialFitOptions::default().iterations)]
    iters: usize,
    /// Seed of every random choice.
    #[arg(long, default_value_t = MaterialFitOptions::default().seed)]
    seed: u64,
    /// Output operator (.json or .safetensors).
    #[arg(short, long)]
    output: PathBuf,
}

/// `gilo spectral colour` arguments.
#[derive(Args)]
pub struct ColourArgs {
    /// A fitted material (M.json / .safetensors), or a material file fitted on the fly with the
    /// defaults (.bfc, .csv matrix).
    #[arg(long)]
    material: PathBuf,
    /// The illuminant: a CSV (fitted on the fly), a 1-d mixture (.json/.safetensors), or the
    /// name of an embedded CIE illuminant (D65, A, FL2, FL11, LED_B3).
    #[arg(long)]
    illuminant: String,
    /// Reflections k.
    #[arg(long, default_value_t = 1)]
    bounces: usize,
    /// fwd (compose, then apply) or bwd (apply k times).
    #[arg(long, default_value = "bwd")]
    method: String,
}

/// `gilo spectral bias-table` arguments.
#[derive(Args)]
pub struct BiasTableArgs {
    /// Material files (default: the embedded HERPIORA.BFC).
    materials: Vec<PathBuf>,
    /// Float budget of each fitted material.
    #[arg(long, default_value_t = gilo_spectral::material_fit::DEFAULT_MAX_FLOATS)]
    max_floats: usize,
    /// Write table.md and table.json here.
    #[arg(long)]
    out: Option<PathBuf>,
}

/// Runs a `gilo spectral` subcommand.
pub fn run(cmd: SpectralCommand) -> Result<(), GiloError> {
    match cmd {
        SpectralCommand::FitSpectrum(a) => fit_spectrum(a),
        SpectralCommand::FitMaterial(a) => fit_material_cmd(a),
        SpectralCommand::Colour(a) => colour(a),
        SpectralCommand::BiasTable(a) => bias_table(a),
        SpectralCommand::SpectraTable(a) => spectra_table(a),
        SpectralCommand::Render(a) => crate::spectral_render::run(a),
        SpectralCommand::Compare(a) => crate::spectral_compare::run(a),
        SpectralCommand::Demo(a) => crate::spectral_compare::demo(a),
    }
}

fn fit_spectrum(a: FitSpectrumArgs) -> Result<(), GiloError> {
    let table = Table::read(&a.input)?;
    table.check_non_negative().map_err(|e| e.in_file(&a.input))?;
    let columns = match &a.column {
        Some(name) => vec![table.column_index(name).map_err(|e| e.in_file(&a.input))?],
        None => (0..table.columns.len()).collect(),
    };
    let budget = match (a.gaussians, a.target_rel_l2) {
        (Some(0), _) => return Err(GiloError::InvalidArgument("--gaussians must be at least 1".into())),
        (Some(n), _) => CurveBudget::Lobes(n),
        (None, Some(e)) => CurveBudget::TargetRelL2 { rel_l2: e, max_lobes: a.max_gaussians },
        (None, None) => unreachable!("clap requires one of them"),
    };
    let start = Instant::now();
    let (mut m, errors) = fit_columns(&table, &columns, budget).map_err(|e| e.in_file(&a.input))?;
    let names: Vec<&String> = columns.iter().map(|&c| &table.names[c]).collect();
    m.meta.insert(
        "fit".into(),
        json!({"source": a.input.display().to_string(), "columns": names, "rel_l2": errors, "seconds": start.elapsed().as_secs_f64()}),
    );
    write_mixture(&a.output, &m)?;
    for (n, e) in names.iter().zip(&errors) {
        println!("{n}: rel L2 {e:.5}");
    }
    println!("{} lobes → {}", m.len(), a.output.display());
    Ok(())
}

fn fit_options(
    gaussians: Option<usize>,
    max_floats: Option<usize>,
    iters: usize,
    seed: u64,
) -> Result<MaterialFitOptions, GiloError> {
    let mut o = match (gaussians, max_floats) {
        (Some(n), _) => MaterialFitOptions::with_off_lobes(n),
        (None, Some(f)) => MaterialFitOptions::for_floats(f)?,
        (None, None) => MaterialFitOptions::default(),
    };
    o.iterations = iters;
    o.seed = seed;
    Ok(o)
}

fn fit_material_cmd(a: FitMaterialArgs) -> Result<(), GiloError> {
    let material = Bispectral::read(&a.input)?;
    let options = fit_options(a.gaussians, a.max_floats, a.iters, a.seed)?;
    let start = Instant::now();
    let fitted = fit_material(&MeasuredOperator::new(&material), &options).map_err(|e| e.in_file(&a.input))?;
    write_hybrid(&a.output, &fitted.operator)?;
    println!(
        "{}: {} floats, reflectance rel L2 {:.4}, off-diagonal rel L2 {:.4}, {:.1} s → {}",
        material.name,
        fitted.operator.float_count(),
        fitted.diag_rel_l2,
        fitted.off_rel_l2,
        start.elapsed().as_secs_f64(),
        a.output.display()
    );
    Ok(())
}

fn is_mixture_file(p: &Path) -> bool {
    matches!(
        p.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref(),
        Some("json" | "safetensors")
    )
}

/// A fitted operator file, or a material file fitted with the defaults.
fn load_material(path: &Path) -> Result<HybridOperator, GiloError> {
    let is_model = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("json"))
        && std::fs::read(path).ok().is_some_and(|b| String::from_utf8_lossy(&b).contains("quantum_yield"));
    if is_mixture_file(path) && !is_model {
        return read_hybrid(path);
    }
    let m = Bispectral::read(path)?;
    Ok(fit_material(&MeasuredOperator::new(&m), &MaterialFitOptions::default()).map_err(|e| e.in_file(path))?.operator)
}

/// An illuminant by embedded name, mixture file, or CSV (fitted on the fly).
fn load_illuminant(spec: &str) -> Result<Mixture, GiloError> {
    let (table, source) = match embedded_illuminant(spec) {
        Some(t) => (t, PathBuf::from(spec)),
        None => {
            let path = PathBuf::from(spec);
            if is_mixture_file(&path) {
                let m = read_mixture(&path)?;
                if m.dim() != 1 || m.channels() != 1 {
                    return Err(
                        GiloError::Dimension("an illuminant must be a 1-d, 1-channel mixture".into()).in_file(&path)
                    );
                }
                return Ok(m);
            }
            (Table::read(&path)?, path)
        }
    };
    table.check_non_negative().map_err(|e| e.in_file(&source))?;
    fit_columns(&table, &[0], ILLUMINANT_BUDGET).map(|(m, _)| m).map_err(|e| e.in_file(&source))
}

fn colour(a: ColourArgs) -> Result<(), GiloError> {
    let method: Method = a.method.parse()?;
    if a.bounces == 0 {
        return Err(GiloError::InvalidArgument("--bounces must be at least 1".into()));
    }
    let illuminant = load_illuminant(&a.illuminant)?;
    let op = load_material(&a.material)?;
    if op.off().is_empty() && op.diag().is_empty() {
        return Err(
            GiloError::InvalidArgument("the operator is empty (it reflects nothing)".into()).in_file(&a.material)
        );
    }
    let (cmf, _) = fit_cmf(&cmf_table(), DEFAULT_CMF_LOBES)?;
    let c = closed_form_colour(&op, &illuminant, &cmf, a.bounces, method)?;
    println!("{}", json!({"xyz": c.xyz, "linear_srgb": c.linear_srgb}));
    Ok(())
}

fn bias_table(a: BiasTableArgs) -> Result<(), GiloError> {
    let materials: Vec<Bispectral> = if a.materials.is_empty() {
        vec![gilo_spectral::bispectral::parse_bfc("HERPIORA".into(), gilo_spectral::HERPIORA_BFC)?]
    } else {
        a.materials.iter().map(|p| Bispectral::read(p)).collect::<Result<_, _>>()?
    };
    let cmf_t = cmf_table();
    let (cmf, _) = fit_cmf(&cmf_t, DEFAULT_CMF_LOBES)?;
    let illuminants: Vec<Illuminant> =
        BIAS_ILLUMINANTS.iter().map(|n| Illuminant::embedded(n)).collect::<Result<_, _>>()?;
    let options = MaterialFitOptions::for_floats(a.max_floats)?;
    let mut rows: Vec<BiasRow> = Vec::new();
    for m in &materials {
        let measured = MeasuredOperator::new(m);
        let fitted = fit_material(&measured, &options)?;
        tracing::info!(material = %m.name, floats = fitted.operator.float_count(), off_rel_l2 = fitted.off_rel_l2, "fitted");
        rows.extend(bias_rows(&measured, &fitted.operator, &cmf_t, &cmf, &illuminants, &[1, 3])?);
    }
    let table = markdown(&rows);
    print!("{table}");
    for k in [1, 3] {
        let of_k: Vec<&BiasRow> = rows.iter().filter(|r| r.bounces == k).collect();
        let mean = |f: fn(&BiasRow) -> f64| of_k.iter().map(|r| f(r)).sum::<f64>() / of_k.len().max(1) as f64;
        println!(
            "k = {k}: mean ΔE00 fitted {:.3}, closed form {:.3}, piecewise-constant {:.3}",
            mean(|r| r.fitted),
            mean(|r| r.closed_form),
            mean(|r| r.piecewise_constant)
        );
    }
    if let Some(dir) = a.out {
        std::fs::create_dir_all(&dir).map_err(|e| GiloError::Io(e).in_file(&dir))?;
        write_json(
            &dir.join("table.json"),
            &serde_json::to_value(&rows).map_err(|e| GiloError::Format(e.to_string()))?,
        )?;
        gilo_core::io::write_atomically(&dir.join("table.md"), table.as_bytes())?;
    }
    Ok(())
}

fn spectra_table(a: SpectraTableArgs) -> Result<(), GiloError> {
    let counts: Vec<usize> = crate::args::parse_list(&a.lobes, "--lobes")?;
    if counts.contains(&0) {
        return Err(GiloError::InvalidArgument("--lobes: counts must be at least 1".into()));
    }
    let cmf = cmf_table();
    println!("| CMF | params | x̄ rel L2 | ȳ rel L2 | z̄ rel L2 | seconds |\n|---|---|---|---|---|---|");
    for &n in &counts {
        let start = Instant::now();
        let (_, e) = fit_cmf(&cmf, n)?;
        let params = 3 * n * 3;
        println!(
            "| {n} Gaussians each | {params} | {:.4} | {:.4} | {:.4} | {:.2} |",
            e[0],
            e[1],
            e[2],
            start.elapsed().as_secs_f64()
        );
    }
    let w = [0, 1, 2].map(|c| rel_l2_on_samples(&cmf, c, |l| wyman_2013(c, l)));
    println!(
        "| Wyman et al. 2013 multi-lobe | {WYMAN_2013_PARAMETERS} | {:.4} | {:.4} | {:.4} | – |",
        w[0], w[1], w[2]
    );
    println!(
        "\n| illuminant | {} |\n|---|{}",
        counts.iter().map(|n| format!("{n} lobes")).collect::<Vec<_>>().join(" | "),
        "---|".repeat(counts.len())
    );
    for name in EMBEDDED_ILLUMINANTS {
        let t = embedded_illuminant(name).expect("embedded");
        let errors = counts
            .iter()
            .map(|&n| fit_columns(&t, &[0], CurveBudget::Lobes(n)).map(|(_, e)| format!("{:.4}", e[0])))
            .collect::<Result<Vec<_>, _>>()?;
        println!("| {name} | {} |", errors.join(" | "));
    }
    Ok(())
}
