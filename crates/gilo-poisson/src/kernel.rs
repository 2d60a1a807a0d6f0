//! Fitting the Poisson kernel P(x, y, z) as a 3D mixture through its slices at z (the paper's
//! §5.1, Fig. 7): condition at each reference bin's z, splat with the interior mask, compare.

use crate::domain::Domain;
use crate::faces::{FACE_BAND_KEY, FACE_BAND_PIXELS, FaceBands};
use crate::layer::layer_width;
use crate::reference::ReferenceVolume;
use crate::wos::WosOptions;
use gilo_core::{Mixture, Result};
use gilo_fit::fit::{Budget, Evaluation, FitConfig, Fitter};
use gilo_fit::slicer::VolumeSlicer;
use gilo_fit::tone::Tone;
use gilo_image::Filter;
use gilo_raster::render::Backend;
use serde_json::json;
use std::sync::atomic::AtomicBool;

/// The reference volume as a slicer: slice b at `z = (b + ½)/B`, masked to the interior, over
/// the domain's bounding box, with the filter of the reference's footprint (point values at
/// pixel centres, or pixel averages), split in z by the boundary's spans (a slice in curve c's
/// span sees only the lobes of that span, and their images at `z ± p_c` on a closed curve, as
/// the solve pairs them with `g`). Slices are taken at the bin centres, unfiltered in z: the z
/// filters tried (blurring by `Δz²/12` or `Δz²/2π`) helped one domain and hurt another
/// (docs/ARCHITECTURE.md). On a domain with slits, the slices render through the face cut of
/// [`reference_faces`], as the solve will.
pub fn kernel_slicer(domain: &Domain, reference: &ReferenceVolume) -> Result<VolumeSlicer> {
    let masks = vec![reference.mask.clone(); reference.slices.len()];
    let slicer = VolumeSlicer::new(reference.slices.clone(), Some(masks))?
        .with_domain(reference.bbox)?
        .with_z_spans(reference.z_spans.clone())?
        .with_filter(reference.options.footprint);
    match reference_faces(domain, reference)? {
        Some(faces) => {
            let interior: Vec<bool> = reference.mask.iter().map(|&m| m > 0.0).collect();
            slicer.with_lobe_mask(faces.lobe_mask(faces.pixel_ids(domain, &reference.grid()?, &interior)))
        }
        None => Ok(slicer),
    }
}

/// The face cut of a kernel fitted to `reference` on `domain`: a band
/// [`FACE_BAND_PIXELS`] reference pixels wide, or `None` without slits.
pub fn reference_faces(domain: &Domain, reference: &ReferenceVolume) -> Result<Option<FaceBands>> {
    FaceBands::new(domain, FACE_BAND_PIXELS * layer_width(reference.bbox, reference.width, reference.height))
}

/// Reference z bins per slice of a step's batch: each step draws one slice per this many bins.
pub const BINS_PER_BATCH_SLICE: usize = 16;

/// The fewest slices per step.
pub const MIN_BATCH: usize = 8;

/// The slices per step for a reference of `z_bins` bins: one per [`BINS_PER_BATCH_SLICE`] bins,
/// at least [`MIN_BATCH`]. So in the default 4000 iterations every bin is drawn about 250 times
/// whatever the bin count, and a lobe's z extent sees a gradient as often on the star's 256
/// bins as on the disk's 128. With the batch fixed at 8, the star's bins were drawn half as
/// often as the disk's: its 3000-lobe fit read slice rel L2 0.144 and 2.85% on a narrow spike
/// against WoS; at 16 slices a step (or 8000 iterations, the same work) it reads 0.087 and
/// 2.38% (docs/ARCHITECTURE.md).
pub fn batch_for_bins(z_bins: usize) -> usize {
    (z_bins / BINS_PER_BATCH_SLICE).max(MIN_BATCH)
}

/// The fit settings that suit a Poisson kernel on a reference of `z_bins` bins: linear values
/// (the solve is linear in P), and [`batch_for_bins`] slices per step, so that every lobe's z
/// extent sees a gradient often enough. The objective stays L1 + D-SSIM, the recipe of the
/// shipped kernels; [`Objective::L2`] is unbiased on the reference's counts and lowered the
/// rim's mass deficit on a holed star, but converged slower on the holed disk
/// (docs/ARCHITECTURE.md).
pub fn fit_config(budget: Budget, iterations: usize, seed: u64, z_bins: usize) -> FitConfig {
    FitConfig { budget, iterations, seed, tone: Tone::Linear, batch: batch_for_bins(z_bins), ..Default::default() }
}

/// How a kernel is made from scratch: the WoS reference and the fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KernelRecipe {
    /// Reference pixels per side.
    pub res: u32,
    /// Reference z bins.
    pub z_bins: usize,
    /// Walks per pixel.
    pub walks: u32,
    /// What a reference pixel holds (its centre value or its average); the fit's filter follows.
    pub footprint: Filter,
    /// Lobes.
    pub lobes: usize,
    /// Fit iterations (each a batch of slices).
    pub iterations: usize,
    /// Seed of the reference and the fit.
    pub seed: u64,
}

/// The recipe of the disk kernel shipped with `gilo poisson demo`: 1200 lobes fitted to the pixel
/// averages on a 96² grid of 128 z bins × 12000 walks per pixel. Measured against the closed form
/// on held-out spikes at 128² and 256² (r ≤ 0.95): point values at 64² left a sub-pixel lobe
/// unconstrained between samples (6.1%); pixel averages at 64² gave 2.0–2.2% along the axes, where
/// the rim pixels' averages vary most within a pixel; at 96² every case is within 1.75%; at 128²
/// the same 1200 lobes underfit the interior (2.9%).
pub const DISK_RECIPE: KernelRecipe = KernelRecipe {
    res: 96,
    z_bins: 128,
    walks: 12000,
    footprint: Filter::Pixel,
    lobes: 1200,
    iterations: 4000,
    seed: 1,
};

/// The recipe of the star kernel shipped with `gilo poisson demo`: 3000 lobes fitted to the pixel
/// averages on a 128² grid of 256 z bins × 16000 walks per pixel, the bins of
/// [`default_z_bins`](crate::reference::default_z_bins) for its thin arms, fitted at
/// [`batch_for_bins`]'s 16 slices a step.
///
/// The z bins were the first limit: with 128 bins (at 64², 1200 lobes) the kernel read 2.9% on
/// Re (x+iy)³ over the interior, nearly all of it within 0.05 of the boundary, and neither 2400
/// lobes, an L2 objective, a densify schedule that stops halfway nor one without merging helped;
/// with 256 bins it read 1.6%. The grid was the second: at 64² an arm is three reference pixels
/// wide, so a rim pixel's harmonic measure is blurred with the other side of the arm, and a
/// narrow spike on one side read 5.4% against WoS; at 128² with 3000 lobes it reads 3.8% (1.3%
/// on Re (x+iy)³). Beyond 0.05 of the boundary x² − y² reads 7.9%, in the body where the arms
/// meet and the function is small (2.7% with the 128-bin kernel). The third was the batch: at 8
/// slices a step each bin was drawn half as often as the disk's ([`batch_for_bins`]); at 16 the
/// same reference and lobes read 1.1 / 2.4 / 2.0% against WoS at 4096 walks (wide lobe, narrow
/// spike, sum) and 0.78% on Re (x+iy)³.
pub const STAR_RECIPE: KernelRecipe = KernelRecipe { res: 128, z_bins: 256, walks: 16000, lobes: 3000, ..DISK_RECIPE };

/// The recipe of the `occluder` kernel shipped with `gilo poisson demo`: the CLI defaults
/// (`gilo poisson reference --res 64`, 128 bins, then `gilo poisson fit --gaussians 1200`).
/// Refitted once the fit kept each lobe in its span (the wall's and the square's) and the
/// reference bin across the two spans read the wall's density only: against WoS at 4096 walks
/// (ε = 1e-4 of the diagonal), 128², 1.13 / 1.96 / 1.50% on the wide lobe, the narrow spike and
/// the sum, against 1.19 / 1.94 / 1.77% before (1.16 / 1.94 / 1.72% with the wrap alone).
pub const COMPLEX_RECIPE: KernelRecipe = KernelRecipe { res: 64, ..DISK_RECIPE };

/// The recipe of the `open-curve` kernel shipped with `gilo poisson demo`: the occluder's, with
/// 3000 lobes, fitted through the face cut of its slit ([`crate::faces`]). Against WoS at 4096
/// walks, 128²: 1200 lobes read 1.5 / 3.8 / 2.5% (wide lobe, narrow spike, sum) and 2.3% on
/// opposite faces; 3000 read 1.4 / 3.2 / 2.5% and 2.1% (545 s of fit on one core). A 128²
/// reference with 3000 lobes read 3.9% on Re (x+iy)³ (a blob in the open interior), against
/// 1.9%; it was not kept. Neither were a 96² reference (Re (x+iy)³ 5.3%, worst pixel 33% of the
/// peak, at the slit's left tip), 8000 iterations at 64² (slice rel L2 0.100 → 0.092, but
/// 1.3 / 3.1 / 2.7% against WoS) nor a cut starting three bands from the tips instead of one
/// (1.2 / 3.0 / 2.5%, Re (x+iy)³ 2.3%): the narrow spike sits on the left wall beside that tip,
/// and its error lies between the two. That error was the fit's, at the left tip, which is
/// where the slit's span ends: the slit's lobes stepping past z = 1 became the square's (now
/// [`gilo_fit::slicer::Slicer::wrap_mean`] keeps them), and the reference bin holding the
/// square's span end, 0.61 of it on the slit, read the slit's density there 39% low (now
/// [`crate::reference::SpanBins`]). With both, the same recipe reads 1.24 / 2.27 / 1.81% and
/// 1.98% on opposite faces (WoS at 4096 walks with ε = 1e-4 of the diagonal, 128²; the spike
/// 1.53% net of the reference's noise), and 1.05 / 1.36 / 0.31% on x² − y², Re (x+iy)³ and
/// eˣ cos y (1.14 / 1.73 / 0.31% before); with the wrap alone 1.22 / 2.83 / 1.98%. Not kept
/// either: 16 slices a step (2.69% on the spike but 2.78% on the sum and 3.3% on Re (x+iy)³)
/// and a 48000-walk reference (its kernel's own share of the slice error did not fall: 0.097
/// against 0.096).
pub const OPEN_CURVE_RECIPE: KernelRecipe = KernelRecipe { lobes: 3000, ..COMPLEX_RECIPE };

/// The recipe of the `octopus` kernel shipped with `gilo poisson demo`: the CLI defaults at
/// `--res 64` and `--gaussians 3000` (512 z bins for its L²/A of 345, so 32 slices a step). The
/// curled arms taper below a reference pixel, where no kernel fitted on the grid resolves the
/// harmonic measure; the solve's boundary layer bridges them ([`crate::layer`]'s gaps). Against
/// WoS at 4096 walks, 128²: 1200 lobes read 1.10 / 2.39 / 2.05% (wide lobe, narrow spike, sum)
/// and 1.7% beyond 0.05 of the boundary on x² − y²; 3000 read 1.02 / 2.39 / 1.92% and 1.1%.
pub const OCTOPUS_RECIPE: KernelRecipe = KernelRecipe { res: 64, z_bins: 512, lobes: 3000, ..DISK_RECIPE };

/// Makes a kernel by `recipe`: the WoS reference, then [`fit_kernel`] with [`fit_config`].
pub fn make_kernel(
    domain: &crate::domain::Domain,
    recipe: &KernelRecipe,
    progress: &mut dyn FnMut(&gilo_fit::fit::Progress),
) -> Result<(Mixture, Evaluation)> {
    let opts = WosOptions::for_domain(domain).with_footprint(recipe.footprint);
    let reference = crate::reference::harmonic_measure_with(
        domain,
        recipe.res,
        recipe.res,
        recipe.z_bins,
        recipe.walks,
        recipe.seed,
        &opts,
    )?;
    let config = fit_config(Budget::Lobes(recipe.lobes), recipe.iterations, recipe.seed, reference.z_bins);
    fit_kernel(domain, &reference, config, Backend::Cpu, &AtomicBool::new(false), progress)
}

/// Fits the kernel; the result is a kernel with out_dim 2 (x, y) and input z, with the fit's
/// provenance in its metadata, and its errors against the reference slices. `progress` sees
/// each iteration.
pub fn fit_kernel(
    domain: &crate::domain::Domain,
    reference: &ReferenceVolume,
    config: FitConfig,
    backend: Backend,
    stop: &AtomicBool,
    progress: &mut dyn FnMut(&gilo_fit::fit::Progress),
) -> Result<(Mixture, Evaluation)> {
    let slicer = kernel_slicer(domain, reference)?;
    let mut fitter = Fitter::new(&slicer, config, backend)?;
    fitter.run(None, stop, progress)?;
    finish_kernel(&fitter, domain, reference)
}

/// The kernel of a finished (or interrupted and resumed) fit over [`kernel_slicer`]: out_dim 2,
/// the fit's provenance, the domain and its z spans in its metadata, and its errors against the
/// reference slices.
pub fn finish_kernel(
    fitter: &Fitter,
    domain: &crate::domain::Domain,
    reference: &ReferenceVolume,
) -> Result<(Mixture, Evaluation)> {
    let eval = fitter.evaluate()?;
    let mut kernel = fitter.mixture()?;
    kernel.set_out_dim(Some(2))?;
    let state = fitter.state();
    kernel.meta.insert(
        "provenance".into(),
        json!({"operation": "poisson kernel fit", "seed": state.config.seed, "iterations": state.iteration,
               "psnr_db": eval.psnr_db, "rel_l2": eval.rel_l2, "reference": {"width": reference.width, "height": reference.height,
               "z_bins": reference.z_bins, "walks": reference.walks, "seed": reference.seed,
               "footprint": reference.options.footprint}}),
    );
    kernel.meta.insert("domain".into(), json!(domain.to_json()));
    kernel.meta.insert("z_spans".into(), json!(reference.z_spans));
    if let Some(faces) = reference_faces(domain, reference)? {
        kernel.meta.insert(FACE_BAND_KEY.into(), json!(faces.band()));
    }
    Ok((kernel, eval))
}

/// The domain a fitted kernel was made for (stored in its metadata by [`fit_kernel`]).
pub fn kernel_domain(kernel: &Mixture) -> Result<crate::domain::Domain> {
    let text = kernel.meta.get("domain").and_then(|v| v.as_str()).ok_or_else(|| {
        gilo_core::GiloError::Format("the kernel's metadata has no \"domain\" (fit it with gilo poisson fit)".into())
    })?;
    let domain = crate::domain::Domain::from_json_str(text)?;
    // The z convention is part of the kernel: one fitted before slits had two faces (one z per
    // point of an open curve) would read the wrong values.
    if let Some(stored) = kernel.meta.get("z_spans") {
        let spans = serde_json::to_value(domain.z_spans()).map_err(|e| gilo_core::GiloError::Format(e.to_string()))?;
        if *stored != spans {
            return Err(gilo_core::GiloError::Format(
                "the kernel's z spans do not match its domain's (it was fitted under an older boundary parameter, \
                 with one z per point of an open curve); refit it with gilo poisson reference and gilo poisson fit"
                    .into(),
            ));
        }
    }
    // A bad face band is the file's fault too: refuse it with the domain.
    FaceBands::of_kernel(kernel, &domain)?;
    Ok(domain)
}
