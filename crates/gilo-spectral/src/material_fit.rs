//! Fitting a measured material as a hybrid operator (the paper's Eq. 19): the reflectance
//! diagonal as a non-negative 1-d mixture r(λ) (gilo-fit's curve fitter), the off-diagonal
//! density as a 2-d mixture K_off(λo, λi) (gilo-fit's image fitter, on the Stokes-masked data).
//!
//! Both fits run in normalised wavelengths `u = (λ − 300 nm) / 530 nm`, so the image fitter's
//! unit-free learning rates apply, and the result is mapped back to nm exactly (an affine map:
//! means shift and scale, covariances scale by the span², masses are unchanged).

use crate::measured::MeasuredOperator;
#[cfg(doc)]
use crate::measured::STOKES_TOLERANCE_NM;
use crate::table::{LAMBDA_RANGE, grid};
use gilo_core::hybrid::HybridOperator;
use gilo_core::{GiloError, Mixture, Result};
use gilo_fit::curve::{Curve, CurveBudget, CurveFitOptions, CurveSample, fit_curve};
use gilo_fit::fit::{Budget, FitConfig, Fitter};
use gilo_fit::slicer::ImageSlicer;
use gilo_image::Filter;
use gilo_image::Image;
use gilo_raster::render::Backend;
use serde_json::json;
use std::sync::atomic::AtomicBool;

/// Floats of one 1-channel 1-d lobe (weight, mean, variance).
pub const DIAG_LOBE_FLOATS: usize = 3;
/// Floats of one 1-channel 2-d lobe (weight, 2 mean, 3 covariance).
pub const OFF_LOBE_FLOATS: usize = 6;

/// The memory budget the defaults meet: 150 floats per material (issue target).
pub const DEFAULT_MAX_FLOATS: usize = 150;

/// How a material is fitted.
#[derive(Debug, Clone, PartialEq)]
pub struct MaterialFitOptions {
    /// Lobes of the reflectance r(λ).
    pub diag_lobes: usize,
    /// Lobes of the off-diagonal K_off (0: a non-fluorescent fit).
    pub off_lobes: usize,
    /// Iterations of the off-diagonal image fit.
    pub iterations: usize,
    /// Seed of the image fit.
    pub seed: u64,
    /// Pixel size of the off-diagonal reference image, nm.
    pub pixel_nm: f64,
}

impl Default for MaterialFitOptions {
    fn default() -> Self {
        Self::for_floats(DEFAULT_MAX_FLOATS).expect("the default budget is valid")
    }
}

impl MaterialFitOptions {
    /// The split of a float budget: a third of it (at most 10 lobes) to the reflectance, the
    /// rest to the off-diagonal.
    pub fn for_floats(max_floats: usize) -> Result<Self> {
        if max_floats < DIAG_LOBE_FLOATS + OFF_LOBE_FLOATS {
            return Err(GiloError::InvalidArgument(format!(
                "--max-floats {max_floats} is below one lobe of each part ({} floats)",
                DIAG_LOBE_FLOATS + OFF_LOBE_FLOATS
            )));
        }
        let diag_lobes = (max_floats / 3 / DIAG_LOBE_FLOATS).clamp(1, 10);
        let off_lobes = (max_floats - diag_lobes * DIAG_LOBE_FLOATS) / OFF_LOBE_FLOATS;
        Ok(Self { diag_lobes, off_lobes, iterations: 2000, seed: 1, pixel_nm: 5.0 })
    }

    /// A fixed off-diagonal lobe count with the default reflectance lobes.
    pub fn with_off_lobes(off_lobes: usize) -> Self {
        Self { off_lobes, ..Self::default() }
    }

    /// The floats these options use at most.
    pub fn max_floats(&self) -> usize {
        self.diag_lobes * DIAG_LOBE_FLOATS + self.off_lobes * OFF_LOBE_FLOATS
    }
}

/// A fitted material and what the fit measured.
#[derive(Debug, Clone)]
pub struct FittedMaterial {
    /// The hybrid operator, in nm.
    pub operator: HybridOperator,
    /// Relative L2 of r(λ) on its samples.
    pub diag_rel_l2: f64,
    /// Relative L2 of K_off on the reference image (masked), or 0 without fluorescence.
    pub off_rel_l2: f64,
}

const SPAN: f64 = LAMBDA_RANGE[1] - LAMBDA_RANGE[0];

fn to_unit(lambda: f64) -> f64 {
    (lambda - LAMBDA_RANGE[0]) / SPAN
}

/// Maps a mixture fitted in normalised wavelengths back to nm, its weights times
/// `weight_factor` (a fitted *function* of u keeps its values when its masses grow by the span
/// per axis; a fitted *density* keeps its masses).
fn to_nm(m: &Mixture, weight_factor: f64) -> Result<Mixture> {
    let d = m.dim();
    let mut out = Mixture::new(d, m.channels())?;
    out.set_out_dim(m.out_dim())?;
    for l in m.lobes() {
        let mean: Vec<f64> = l.mean.iter().map(|u| LAMBDA_RANGE[0] + SPAN * u).collect();
        let cov: Vec<f64> = l.cov.iter().map(|c| c * SPAN * SPAN).collect();
        let weight: Vec<f64> = l.weight.iter().map(|w| w * weight_factor).collect();
        out.push(&weight, &mean, &cov)?;
    }
    Ok(out)
}

/// Fits r(λ): the measured reflectance sampled every 2 nm over [`LAMBDA_RANGE`], non-negative.
pub fn fit_reflectance(m: &MeasuredOperator, lobes: usize) -> Result<(Mixture, f64)> {
    let lambda = grid(LAMBDA_RANGE[0], LAMBDA_RANGE[1], 2.0);
    let y: Vec<f64> = lambda.iter().map(|&l| m.reflectance(l)).collect();
    let curve = Curve::new(lambda.iter().map(|&l| to_unit(l)).collect(), y)?;
    let options = CurveFitOptions {
        budget: CurveBudget::Lobes(lobes),
        non_negative: true,
        sample: CurveSample::Point,
        ..CurveFitOptions::default()
    };
    let fit = fit_curve(&curve, &options)?;
    Ok((to_nm(&fit.mixture, SPAN)?, fit.rel_l2))
}

/// The off-diagonal reference image over (λo, λi) in normalised wavelengths.
///
/// The Stokes mask is applied to the data ([`MeasuredOperator`] zeroes `λo < λi −
/// STOKES_TOLERANCE_NM`), and the loss sees those zeros: a loss mask that ignored the
/// anti-Stokes region let lobes spill into it, which on HERPIORA under illuminant A cost
/// ΔE₀₀ 5.9 instead of 0.26.
pub fn off_diagonal_slicer(m: &MeasuredOperator, pixel_nm: f64) -> Result<ImageSlicer> {
    let ([o0, o1], [i0, i1]) = (m.emission_range(), m.excitation_range());
    let (w, h) = (((o1 - o0) / pixel_nm).round().max(1.0) as u32, ((i1 - i0) / pixel_nm).round().max(1.0) as u32);
    let (ho, hi) = ((o1 - o0) / w as f64, (i1 - i0) / h as f64);
    let mut data = Vec::with_capacity((w * h) as usize);
    for j in 0..h {
        let li = i0 + (j as f64 + 0.5) * hi;
        for i in 0..w {
            let lo = o0 + (i as f64 + 0.5) * ho;
            // Density per unit² of the normalised coordinates.
            data.push((m.density(lo, li) * SPAN * SPAN) as f32);
        }
    }
    let image = Image::from_data(w, h, 1, data)?;
    Ok(ImageSlicer::new(image)?
        .with_domain([to_unit(o0), to_unit(i0), to_unit(o1), to_unit(i1)])?
        .with_filter(Filter::Point))
}

/// Fits K_off through the image fitter; an empty kernel when the material does not fluoresce.
pub fn fit_off_diagonal(m: &MeasuredOperator, options: &MaterialFitOptions) -> Result<(Mixture, f64)> {
    let empty = Mixture::new_kernel(2, 1, 1)?;
    if options.off_lobes == 0 || m.off_mass() <= 1e-9 {
        return Ok((empty, 0.0));
    }
    let slicer = off_diagonal_slicer(m, options.pixel_nm)?;
    let config = FitConfig {
        budget: Budget::Lobes(options.off_lobes),
        iterations: options.iterations,
        seed: options.seed,
        checkpoint_every: 0,
        densify_every: 200,
        ..FitConfig::default()
    };
    let mut fitter = Fitter::new(&slicer, config, Backend::Cpu)?;
    fitter.run(None, &AtomicBool::new(false), &mut |_| {})?;
    let rel_l2 = fitter.evaluate()?.rel_l2;
    let mut fitted = to_nm(&fitter.mixture()?, 1.0)?;
    fitted.set_out_dim(Some(1))?;
    Ok((fitted, rel_l2))
}

/// Fits both parts of a material (module docs).
pub fn fit_material(m: &MeasuredOperator, options: &MaterialFitOptions) -> Result<FittedMaterial> {
    if options.diag_lobes == 0 {
        return Err(GiloError::InvalidArgument("the reflectance needs at least one lobe".into()));
    }
    let (diag, diag_rel_l2) = fit_reflectance(m, options.diag_lobes)?;
    let (off, off_rel_l2) = fit_off_diagonal(m, options)?;
    let mut operator = HybridOperator::new(off, diag)?;
    operator.meta.insert(
        "fit".into(),
        json!({
            "material": m.name,
            "diag_lobes": options.diag_lobes,
            "off_lobes": options.off_lobes,
            "diag_rel_l2": diag_rel_l2,
            "off_rel_l2": off_rel_l2,
            "iterations": options.iterations,
            "seed": options.seed,
            "floats": operator.float_count(),
        }),
    );
    Ok(FittedMaterial { operator, diag_rel_l2, off_rel_l2 })
}
