//! Tabulated spectra: CSV files of `lambda, value[, value ...]` rows, read with errors that name
//! the file and line, and evaluated by linear interpolation (zero outside the tabulated range).

use gilo_core::{GiloError, Result};
use std::path::Path;

/// The wavelength range every spectral quantity lives in, in nm: the union of the CIE 1931 CMF
/// range (360–830) and the BFC-450 excitation range (from 300).
pub const LAMBDA_RANGE: [f64; 2] = [300.0, 830.0];

/// A tabulated spectrum with one or more value columns over strictly increasing wavelengths.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    /// Column names after the wavelength (from the header, or `value`, `value2`, ...).
    pub names: Vec<String>,
    /// Wavelengths in nm, strictly increasing.
    pub lambda: Vec<f64>,
    /// `columns[c][i]` is column c at `lambda[i]`.
    pub columns: Vec<Vec<f64>>,
}

impl Table {
    /// A one-column table, validated like a parsed one.
    pub fn single(name: &str, lambda: Vec<f64>, values: Vec<f64>) -> Result<Self> {
        let t = Self { names: vec![name.into()], lambda, columns: vec![values] };
        t.check()?;
        Ok(t)
    }

    /// Parses CSV text: `#` lines are comments, an optional header row (its first field not a
    /// number) names the columns, then `lambda, v1, ...` rows (commas, tabs or spaces).
    pub fn parse(text: &str) -> Result<Self> {
        let mut names: Option<Vec<String>> = None;
        let mut lambda = Vec::new();
        let mut columns: Vec<Vec<f64>> = Vec::new();
        for (n, fields) in data_lines(text) {
            if fields.len() < 2 {
                return Err(GiloError::Format(format!("line {}: expected `lambda, value`", n + 1)));
            }
            if lambda.is_empty() && names.is_none() && fields[0].parse::<f64>().is_err() {
                names = Some(fields[1..].iter().map(|s| s.to_string()).collect());
                continue;
            }
            let values = parse_numbers(&fields, n)?;
            if columns.is_empty() {
                columns = vec![Vec::new(); values.len() - 1];
            } else if values.len() != columns.len() + 1 {
                return Err(GiloError::Format(format!(
                    "line {}: {} values, earlier rows have {}",
                    n + 1,
                    values.len(),
                    columns.len() + 1
                )));
            }
            lambda.push(values[0]);
            for (col, v) in columns.iter_mut().zip(&values[1..]) {
                col.push(*v);
            }
        }
        let names = match names {
            Some(n) if n.len() == columns.len() => n,
            Some(n) => {
                return Err(GiloError::Format(format!(
                    "the header names {} columns but the rows have {}",
                    n.len(),
                    columns.len()
                )));
            }
            None => {
                (0..columns.len()).map(|c| if c == 0 { "value".into() } else { format!("value{}", c + 1) }).collect()
            }
        };
        let t = Self { names, lambda, columns };
        t.check()?;
        Ok(t)
    }

    /// Reads a CSV file ([`Table::parse`]); errors name the file.
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| GiloError::Io(e).in_file(path))?;
        Self::parse(&text).map_err(|e| e.in_file(path))
    }

    /// Checks ≥ 2 rows, finite values, strictly increasing wavelengths inside [`LAMBDA_RANGE`].
    fn check(&self) -> Result<()> {
        if self.lambda.len() < 2 || self.columns.is_empty() {
            return Err(GiloError::Format("a spectrum needs at least two rows of `lambda, value`".into()));
        }
        if let Some((i, _)) =
            self.columns.iter().chain([&self.lambda]).flatten().enumerate().find(|(_, v)| !v.is_finite())
        {
            return Err(GiloError::NonFinite(format!("value {i} of the table is not finite")));
        }
        if let Some(w) = self.lambda.windows(2).find(|w| w[1] <= w[0]) {
            return Err(GiloError::Format(format!("wavelengths must increase strictly ({} then {})", w[0], w[1])));
        }
        let [lo, hi] = LAMBDA_RANGE;
        let (first, last) = (self.lambda[0], self.lambda[self.lambda.len() - 1]);
        if !(first >= lo - 1e-9 && last <= hi + 1e-9) {
            return Err(GiloError::InvalidArgument(format!(
                "wavelengths {first}–{last} nm lie outside the supported {lo}–{hi} nm"
            )));
        }
        Ok(())
    }

    /// Checks that every value is ≥ 0 (emission spectra and reflectances), naming the first bad row.
    pub fn check_non_negative(&self) -> Result<()> {
        for (c, col) in self.columns.iter().enumerate() {
            if let Some(i) = col.iter().position(|v| *v < 0.0) {
                return Err(GiloError::InvalidArgument(format!(
                    "column {} is negative ({}) at {} nm",
                    self.names[c], col[i], self.lambda[i]
                )));
            }
        }
        Ok(())
    }

    /// The index of the column called `name`.
    pub fn column_index(&self, name: &str) -> Result<usize> {
        self.names
            .iter()
            .position(|n| n.eq_ignore_ascii_case(name))
            .ok_or_else(|| GiloError::Format(format!("no column named {name} (columns: {})", self.names.join(", "))))
    }

    /// Column `c` linearly interpolated at `lambda` (0 outside the tabulated range).
    pub fn value(&self, c: usize, lambda: f64) -> f64 {
        interpolate(&self.lambda, &self.columns[c], lambda)
    }

    /// Column `c` sampled at every wavelength of `grid`.
    pub fn resample(&self, c: usize, grid: &[f64]) -> Vec<f64> {
        grid.iter().map(|&l| self.value(c, l)).collect()
    }

    /// The tabulated range `[first, last]` in nm.
    pub fn range(&self) -> [f64; 2] {
        [self.lambda[0], self.lambda[self.lambda.len() - 1]]
    }
}

/// The non-empty, non-comment (`#`) lines of a table, as `(line index, fields)`; fields are
/// separated by commas, tabs, spaces or semicolons.
fn data_lines(text: &str) -> impl Iterator<Item = (usize, Vec<&str>)> {
    text.lines().enumerate().filter_map(|(n, line)| {
        let line = line.trim();
        (!line.is_empty() && !line.starts_with('#'))
            .then(|| (n, line.split([',', '\t', ' ', ';']).filter(|f| !f.is_empty()).collect()))
    })
}

/// Parses every field of line `n` as a number.
fn parse_numbers(fields: &[&str], n: usize) -> Result<Vec<f64>> {
    fields
        .iter()
        .map(|f| f.parse::<f64>())
        .collect::<std::result::Result<Vec<_>, _>>()
        .map_err(|e| GiloError::Format(format!("line {}: {e}", n + 1)))
}

/// Numeric rows of exactly `width` fields (comments and one leading header row skipped), for
/// table-shaped files that are not spectra.
pub fn parse_rows(text: &str, width: usize) -> Result<Vec<Vec<f64>>> {
    let mut rows = Vec::new();
    for (n, fields) in data_lines(text) {
        if rows.is_empty() && fields.first().is_some_and(|f| f.parse::<f64>().is_err()) {
            continue;
        }
        let v = parse_numbers(&fields, n)?;
        if v.len() != width {
            return Err(GiloError::Format(format!("line {}: expected {width} values, got {}", n + 1, v.len())));
        }
        rows.push(v);
    }
    if rows.is_empty() {
        return Err(GiloError::Format("no data rows".into()));
    }
    Ok(rows)
}

/// Piecewise-linear interpolation of `(xs, ys)` at `x`, zero outside `[xs₀, xs_last]`.
pub fn interpolate(xs: &[f64], ys: &[f64], x: f64) -> f64 {
    let n = xs.len();
    if n == 0 || !(x >= xs[0] && x <= xs[n - 1]) {
        return 0.0;
    }
    let k = xs.partition_point(|&v| v <= x).clamp(1, n - 1);
    let t = (x - xs[k - 1]) / (xs[k] - xs[k - 1]);
    ys[k - 1] + t * (ys[k] - ys[k - 1])
}

/// The wavelengths `lo, lo + step, ..., hi` (inclusive, to rounding).
pub fn grid(lo: f64, hi: f64, step: f64) -> Vec<f64> {
    let n = ((hi - lo) / step + 1e-9).floor() as usize + 1;
    (0..n).map(|i| lo + i as f64 * step).collect()
}
