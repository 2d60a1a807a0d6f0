//! Bispectral re-radiation matrices as measured: Labsphere BFC-450 files, plain CSV matrices, and
//! the rank-1 parametric model of Mojzík et al. 2018. All three load into one [`Bispectral`]
//! grid in the BFC convention: emission rows × excitation columns, the diagonal (λo = λi) holding
//! the ordinary reflectance and each off-diagonal value the re-radiation per excitation band of
//! the grid's excitation step (so the per-nm kernel is the value divided by that step).

use crate::table::{LAMBDA_RANGE, Table, grid, interpolate, parse_rows};
use gilo_core::{GiloError, Result};
use serde::Deserialize;
use std::path::Path;

/// A measured (or modelled) re-radiation matrix on a regular grid, in the BFC convention.
#[derive(Debug, Clone, PartialEq)]
pub struct Bispectral {
    /// A name for reports (the file stem).
    pub name: String,
    /// Emission wavelengths λo (rows), nm, regular.
    pub emission: Vec<f64>,
    /// Excitation wavelengths λi (columns), nm, regular.
    pub excitation: Vec<f64>,
    /// `values[o · excitation.len() + i]`: reflectance where λo = λi, re-radiation per
    /// excitation band elsewhere.
    pub values: Vec<f64>,
}

/// Tolerance for matching wavelengths of two grids, nm.
const LAMBDA_EPS: f64 = 1e-6;

fn regular(v: &[f64], what: &str) -> Result<f64> {
    if v.len() < 2 {
        return Err(GiloError::Format(format!("the {what} grid needs at least two wavelengths")));
    }
    let step = v[1] - v[0];
    if !step.is_finite() || step <= 0.0 || v.windows(2).any(|w| ((w[1] - w[0]) - step).abs() > 1e-6 * step.max(1.0)) {
        return Err(GiloError::Format(format!("the {what} wavelengths must be regular and increasing")));
    }
    Ok(step)
}

impl Bispectral {
    /// Validates shape, finiteness, regular grids inside [`LAMBDA_RANGE`], and a non-empty diagonal.
    pub fn new(name: String, emission: Vec<f64>, excitation: Vec<f64>, values: Vec<f64>) -> Result<Self> {
        regular(&emission, "emission")?;
        regular(&excitation, "excitation")?;
        if values.len() != emission.len() * excitation.len() {
            return Err(GiloError::Format(format!(
                "a {}×{} matrix needs {} values, got {}",
                emission.len(),
                excitation.len(),
                emission.len() * excitation.len(),
                values.len()
            )));
        }
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            let (o, e) = (i / excitation.len(), i % excitation.len());
            return Err(GiloError::NonFinite(format!(
                "the value at λo = {} nm, λi = {} nm is not finite",
                emission[o], excitation[e]
            )));
        }
        let [lo, hi] = LAMBDA_RANGE;
        for (what, g) in [("emission", &emission), ("excitation", &excitation)] {
            if g[0] < lo - LAMBDA_EPS || g[g.len() - 1] > hi + LAMBDA_EPS {
                return Err(GiloError::InvalidArgument(format!(
                    "the {what} range {}–{} nm lies outside {lo}–{hi} nm",
                    g[0],
                    g[g.len() - 1]
                )));
            }
        }
        let m = Self { name, emission, excitation, values };
        if m.diagonal().len() < 2 {
            return Err(GiloError::Format(
                "the emission and excitation grids share fewer than two wavelengths (no reflectance diagonal)".into(),
            ));
        }
        Ok(m)
    }

    /// Reads a file by extension: `.bfc` (BFC-450), `.csv` (`lambda_o, lambda_i, value` rows) or
    /// `.json` (the rank-1 model, [`Rank1Model`]). Errors name the file.
    pub fn read(path: &Path) -> Result<Self> {
        let name = path.file_stem().and_then(|s| s.to_str()).unwrap_or("material").to_string();
        let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
        let bytes = std::fs::read(path).map_err(|e| GiloError::Io(e).in_file(path))?;
        let text = String::from_utf8_lossy(&bytes);
        match ext.as_deref() {
            Some("bfc") => parse_bfc(name, &text),
            Some("csv") => parse_matrix_csv(name, &text),
            Some("json") => serde_json::from_str::<Rank1Model>(&text)
                .map_err(|e| GiloError::Format(format!("not a rank-1 material model: {e}")))
                .and_then(|m| m.to_bispectral(name, path.parent().unwrap_or(Path::new(".")))),
            _ => Err(GiloError::InvalidArgument("unknown material extension (use .bfc, .csv or .json)".into())),
        }
        .map_err(|e| e.in_file(path))
    }

    /// The matrix as the CSV that [`parse_matrix_csv`] reads: a header, then one
    /// `lambda_o,lambda_i,value` row per cell, emission-major.
    pub fn to_csv(&self) -> String {
        let mut csv = String::from("lambda_o,lambda_i,value\n");
        let cells = self.emission.iter().flat_map(|lo| self.excitation.iter().map(move |li| (lo, li)));
        for ((lo, li), v) in cells.zip(&self.values) {
            csv.push_str(&format!("{lo},{li},{v}\n"));
        }
        csv
    }

    /// `(λ, reflectance)` on the wavelengths that both grids share.
    pub fn diagonal(&self) -> Vec<(f64, f64)> {
        let n = self.excitation.len();
        self.emission
            .iter()
            .enumerate()
            .filter_map(|(o, &lo)| {
                let i = self.excitation.iter().position(|&li| (li - lo).abs() < LAMBDA_EPS)?;
                Some((lo, self.values[o * n + i]))
            })
            .collect()
    }

    /// The excitation step, nm (the band width of the off-diagonal values).
    pub fn excitation_step(&self) -> f64 {
        self.excitation[1] - self.excitation[0]
    }
}

/// Parses a BFC-450 matrix: `;` comment lines, a line `λo_first λo_last λo_step n_cols λi_first
/// λi_step`, a header `r:c:` with the excitation wavelengths, one row per emission wavelength
/// (λo then n_cols values), and `EOD`.
pub fn parse_bfc(name: String, text: &str) -> Result<Bispectral> {
    let lines: Vec<&str> = text.lines().map(str::trim).collect();
    let header = lines
        .iter()
        .position(|l| l.starts_with("r:c:"))
        .ok_or_else(|| GiloError::Format("no `r:c:` header line: not a BFC-450 matrix".into()))?;
    let numbers = |line: &str, n: usize| -> Result<Vec<f64>> {
        line.split_whitespace()
            .map(|f| f.parse::<f64>().map_err(|e| GiloError::Format(format!("line {}: {e}", n + 1))))
            .collect()
    };
    let spec = header
        .checked_sub(1)
        .map(|k| numbers(lines[k], k))
        .transpose()?
        .filter(|v| v.len() == 6)
        .ok_or_else(|| GiloError::Format("the line before `r:c:` must hold the six grid numbers".into()))?;
    let (o0, o1, ostep, ncols, i0, istep) = (spec[0], spec[1], spec[2], spec[3], spec[4], spec[5]);
    if !(ostep > 0.0 && istep > 0.0 && o1 >= o0 && (1.0..=4096.0).contains(&ncols) && ncols.fract() == 0.0) {
        return Err(GiloError::Format(format!("bad grid line {spec:?}")));
    }
    // Checked as a float: a huge span would saturate the cast and overflow the `+ 1`.
    let steps = ((o1 - o0) / ostep).round();
    if !steps.is_finite() || steps >= 4096.0 {
        return Err(GiloError::Format(format!("{steps} + 1 emission rows is implausible")));
    }
    let nrows = steps as usize + 1;
    let emission = grid(o0, o1, ostep);
    let excitation: Vec<f64> = (0..ncols as usize).map(|k| i0 + k as f64 * istep).collect();
    let listed = numbers(lines[header].trim_start_matches("r:c:"), header)?;
    if listed.len() != excitation.len() || listed.iter().zip(&excitation).any(|(a, b)| (a - b).abs() > LAMBDA_EPS) {
        return Err(GiloError::Format(format!(
            "line {}: the excitation header disagrees with the grid line",
            header + 1
        )));
    }
    let mut values = Vec::with_capacity(nrows * excitation.len());
    let mut row = 0;
    for (k, line) in lines.iter().enumerate().skip(header + 1) {
        if line.is_empty() || line.starts_with(';') {
            continue;
        }
        if line.eq_ignore_ascii_case("EOD") {
            break;
        }
        let v = numbers(line, k)?;
        if row >= nrows || v.len() != excitation.len() + 1 || (v[0] - emission[row]).abs() > LAMBDA_EPS {
            return Err(GiloError::Format(format!(
                "line {}: expected row λo = {} nm with {} values",
                k + 1,
                emission.get(row).copied().unwrap_or(f64::NAN),
                excitation.len()
            )));
        }
        values.extend_from_slice(&v[1..]);
        row += 1;
    }
    if row != nrows {
        return Err(GiloError::Format(format!("the matrix has {row} of its {nrows} emission rows")));
    }
    Bispectral::new(name, emission, excitation, values)
}

/// Parses a CSV of `lambda_o, lambda_i, value` rows (a header row is allowed) covering a full
/// regular grid, in the BFC convention (see the module docs).
pub fn parse_matrix_csv(name: String, text: &str) -> Result<Bispectral> {
    let t = parse_rows(text, 3)?;
    let mut emission: Vec<f64> = t.iter().map(|r| r[0]).collect();
    let mut excitation: Vec<f64> = t.iter().map(|r| r[1]).collect();
    for g in [&mut emission, &mut excitation] {
        g.sort_by(f64::total_cmp);
        g.dedup_by(|a, b| (*a - *b).abs() < LAMBDA_EPS);
    }
    let n = excitation.len();
    // Each (λo, λi) appears once, so the grid has as many cells as the file has rows: checked
    // before the grid is allocated, as a few distinct wavelengths would otherwise claim
    // rows² cells.
    if emission.len().saturating_mul(n) != t.len() {
        return Err(GiloError::Format(format!(
            "{} rows cannot cover the {}×{n} grid of their wavelengths once each",
            t.len(),
            emission.len()
        )));
    }
    let mut values = vec![f64::NAN; emission.len() * n];
    let find = |g: &[f64], x: f64| g.iter().position(|&v| (v - x).abs() < LAMBDA_EPS);
    for r in &t {
        let (o, i) = (find(&emission, r[0]).unwrap_or(0), find(&excitation, r[1]).unwrap_or(0));
        if !values[o * n + i].is_nan() {
            return Err(GiloError::Format(format!("λo = {} nm, λi = {} nm appears twice", r[0], r[1])));
        }
        values[o * n + i] = r[2];
    }
    if values.iter().any(|v| v.is_nan()) || t.iter().any(|r| !r[2].is_finite()) {
        return Err(GiloError::Format(
            "the rows must cover every (λo, λi) of a regular grid once, with finite values".into(),
        ));
    }
    Bispectral::new(name, emission, excitation, values)
}

/// The rank-1 fluorescence model of Mojzík et al. 2018: `K(λo, λi) = q · e(λo) a(λi) + r(λi) δ`,
/// with absorption `a` (0..1), emission `e` normalised to `∫ e = 1`, quantum yield `q` and
/// reflectance `r`. Each spectrum is a CSV path (relative to the JSON file) or inline `[[λ, v], ..]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Rank1Model {
    /// Absorption spectrum a(λi).
    pub absorption: SpectrumSource,
    /// Emission spectrum e(λo) (normalised on load).
    pub emission: SpectrumSource,
    /// Quantum yield q in [0, 1].
    pub quantum_yield: f64,
    /// Reflectance r(λ).
    pub reflectance: SpectrumSource,
    /// Grid step of the materialised matrix, nm (default 5).
    #[serde(default = "default_step")]
    pub step: f64,
}

fn default_step() -> f64 {
    5.0
}

/// A spectrum given inline or as a CSV file.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub enum SpectrumSource {
    /// A CSV path, relative to the model file.
    Path(String),
    /// Inline `[λ, value]` pairs.
    Inline(Vec<[f64; 2]>),
}

impl SpectrumSource {
    fn table(&self, base: &Path, what: &str) -> Result<Table> {
        let t = match self {
            SpectrumSource::Path(p) => Table::read(&base.join(p)),
            SpectrumSource::Inline(rows) => {
                Table::single(what, rows.iter().map(|r| r[0]).collect(), rows.iter().map(|r| r[1]).collect())
            }
        }
        .map_err(|e| GiloError::Format(format!("{what}: {e}")))?;
        t.check_non_negative().map_err(|e| GiloError::Format(format!("{what}: {e}")))?;
        Ok(t)
    }
}

impl Rank1Model {
    /// Materialises the model on a regular grid over the union of its spectra's ranges.
    pub fn to_bispectral(&self, name: String, base: &Path) -> Result<Bispectral> {
        if !(self.quantum_yield.is_finite() && (0.0..=1.0).contains(&self.quantum_yield)) {
            return Err(GiloError::InvalidArgument(format!("quantum_yield {} is not in [0, 1]", self.quantum_yield)));
        }
        if !(self.step.is_finite() && self.step >= 0.5 && self.step <= 50.0) {
            return Err(GiloError::InvalidArgument(format!("step {} nm is not in [0.5, 50]", self.step)));
        }
        let (a, e, r) = (
            self.absorption.table(base, "absorption")?,
            self.emission.table(base, "emission")?,
            self.reflectance.table(base, "reflectance")?,
        );
        let lo = a.range()[0].min(e.range()[0]).min(r.range()[0]);
        let hi = a.range()[1].max(e.range()[1]).max(r.range()[1]);
        let g = grid(lo, hi, self.step);
        let emission_density = e.resample(0, &g);
        let norm: f64 = emission_density.iter().sum::<f64>() * self.step;
        if norm.is_nan() || norm <= 0.0 {
            return Err(GiloError::InvalidArgument("the emission spectrum is zero".into()));
        }
        let n = g.len();
        let mut values = vec![0.0; n * n];
        for o in 0..n {
            for i in 0..n {
                values[o * n + i] = if o == i {
                    interpolate(&r.lambda, &r.columns[0], g[i])
                } else {
                    // Per excitation band: q e(λo)/∫e · a(λi) · step.
                    self.quantum_yield * emission_density[o] / norm * a.value(0, g[i]) * self.step
                };
            }
        }
        Bispectral::new(name, g.clone(), g, values)
    }
}
