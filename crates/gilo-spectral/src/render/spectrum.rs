//! Spectra named in a scene file, each turned into a non-negative 1-d Gaussian mixture over nm:
//!
//! - `{"gaussians": [[mass, mean_nm, sigma_nm], ...]}`: the lobes as written;
//! - `{"illuminant": "D65", "lobes": 8}`: an embedded CIE illuminant, fitted;
//! - `{"table": "file.csv", "lobes": 8}`: a tabulated spectrum (first column), fitted;
//! - `{"mixture": "file.json"}`: a 1-d, 1-channel mixture file;
//! - `{"rgb": [r, g, b]}` (reflectances only): a linear-sRGB albedo upsampled by
//!   [`super::upsample`] and fitted.
//!
//! Tabulated and embedded spectra are scaled to unit luminance, `∫ȳ g / ∫ȳ = 1`, so that their
//! `scale` (default 1) is the luminance of the light; the other forms are taken as they are,
//! times `scale`. A negative, non-finite or zero-width entry is an error.

use crate::colour::{cmf_table, embedded_illuminant};
use crate::spectrum_fit::fit_spectrum;
use crate::table::Table;
use gilo_core::io::read_mixture;
use gilo_core::{GiloError, Mixture, Result};
use gilo_fit::curve::CurveBudget;
use serde::Deserialize;
use std::path::Path;

/// Lobes of a fitted table when the scene file names none.
pub const DEFAULT_TABLE_LOBES: usize = 8;

/// A spectrum as written in a scene file (see the module docs).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpectrumSpec {
    /// `[mass, mean, sigma]` lobes, nm.
    #[serde(default)]
    pub gaussians: Option<Vec<[f64; 3]>>,
    /// The name of an embedded CIE illuminant.
    #[serde(default)]
    pub illuminant: Option<String>,
    /// A CSV spectrum, relative to the scene file.
    #[serde(default)]
    pub table: Option<String>,
    /// A 1-d mixture file, relative to the scene file.
    #[serde(default)]
    pub mixture: Option<String>,
    /// A linear-sRGB albedo in [0, 1] (reflectances only).
    #[serde(default)]
    pub rgb: Option<[f64; 3]>,
    /// Lobes of a fitted table or albedo.
    #[serde(default)]
    pub lobes: Option<usize>,
    /// A factor on the whole spectrum.
    #[serde(default)]
    pub scale: Option<f64>,
}

/// A 1-d, 1-channel mixture of `[mass, mean, sigma]` lobes, checked: masses ≥ 0, σ > 0, finite.
pub fn gaussians(lobes: &[[f64; 3]]) -> Result<Mixture> {
    let mut m = Mixture::new(1, 1)?;
    for (k, &[w, mu, s]) in lobes.iter().enumerate() {
        if !(w.is_finite() && mu.is_finite() && s.is_finite()) {
            return Err(GiloError::NonFinite(format!("lobe {k} [{w}, {mu}, {s}] is not finite")));
        }
        if w < 0.0 {
            return Err(GiloError::InvalidArgument(format!("lobe {k} has a negative mass {w}")));
        }
        if s <= 0.0 {
            return Err(GiloError::InvalidArgument(format!("lobe {k} has a width σ = {s} nm ≤ 0")));
        }
        m.push(&[w], &[mu], &[s * s])?;
    }
    Ok(m)
}

/// `m` times `s`.
pub fn scaled(m: &Mixture, s: f64) -> Result<Mixture> {
    let mut out = Mixture::new(1, 1)?;
    for l in m.lobes() {
        out.push(&[l.weight[0] * s], l.mean, l.cov)?;
    }
    Ok(out)
}

/// `∫ ȳ(λ) t(λ) dλ / ∫ ȳ` over the table's 1 nm samples of ȳ.
fn relative_luminance(t: &Table) -> f64 {
    let cmf = cmf_table();
    let y = cmf.column_index("ybar").expect("the CMF table has ybar");
    let (num, den) =
        cmf.lambda.iter().zip(&cmf.columns[y]).fold((0.0, 0.0), |(n, d), (&l, &yb)| (n + yb * t.value(0, l), d + yb));
    num / den
}

/// A table fitted with `lobes` lobes and scaled to unit luminance.
fn fitted_table(t: &Table, lobes: usize) -> Result<Mixture> {
    t.check_non_negative()?;
    let luminance = relative_luminance(t);
    if !(luminance > 0.0 && luminance.is_finite()) {
        return Err(GiloError::InvalidArgument("the spectrum has no visible energy".into()));
    }
    let fit = fit_spectrum(t, 0, CurveBudget::Lobes(lobes))?;
    scaled(&fit.mixture, 1.0 / luminance)
}

impl SpectrumSpec {
    /// The mixture this entry describes; relative paths are resolved against `base`.
    /// `reflectance` allows `rgb`.
    pub fn resolve(&self, base: &Path, reflectance: bool) -> Result<Mixture> {
        let given = [self.gaussians.is_some(), self.illuminant.is_some(), self.table.is_some(), self.mixture.is_some()]
            .into_iter()
            .chain([self.rgb.is_some()])
            .filter(|b| *b)
            .count();
        if given != 1 {
            return Err(GiloError::Format(
                "a spectrum needs exactly one of gaussians, illuminant, table, mixture, rgb".into(),
            ));
        }
        let lobes = self.lobes.unwrap_or(DEFAULT_TABLE_LOBES);
        if lobes == 0 {
            return Err(GiloError::InvalidArgument("lobes must be at least 1".into()));
        }
        let m = if let Some(g) = &self.gaussians {
            gaussians(g)?
        } else if let Some(name) = &self.illuminant {
            let t = embedded_illuminant(name)
                .ok_or_else(|| GiloError::InvalidArgument(format!("no embedded illuminant called {name}")))?;
            fitted_table(&t, lobes)?
        } else if let Some(file) = &self.table {
            let path = base.join(file);
            fitted_table(&Table::read(&path)?, lobes).map_err(|e| e.in_file(&path))?
        } else if let Some(file) = &self.mixture {
            let path = base.join(file);
            let m = read_mixture(&path)?;
            check_mixture(&m).map_err(|e| e.in_file(&path))?;
            m
        } else {
            let rgb = self.rgb.expect("counted above");
            if !reflectance {
                return Err(GiloError::InvalidArgument("rgb describes a reflectance, not an emission".into()));
            }
            super::upsample::albedo_mixture(rgb, lobes)?
        };
        let scale = self.scale.unwrap_or(1.0);
        if !(scale.is_finite() && scale >= 0.0) {
            return Err(GiloError::InvalidArgument(format!("scale {scale} must be finite and ≥ 0")));
        }
        scaled(&m, scale)
    }
}

/// A spectrum from a file must be 1-d, 1-channel, with non-negative masses.
fn check_mixture(m: &Mixture) -> Result<()> {
    if m.dim() != 1 || m.channels() != 1 {
        return Err(GiloError::Dimension("a spectrum must be a 1-d, 1-channel mixture".into()));
    }
    m.validate()?;
    if let Some(k) = m.lobes().position(|l| l.weight[0] < 0.0) {
        return Err(GiloError::InvalidArgument(format!("lobe {k} of the spectrum has a negative mass")));
    }
    Ok(())
}
