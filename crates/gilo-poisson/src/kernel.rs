//! Fitting the Poisson kernel P(x, y, z) as a 3D mixture through its slices at z (the paper's
//! §5.1, Fig. 7): condition at each reference bin's z, splat with the interior mask, compare.

use crate::reference::ReferenceVolume;
use gilo_core::{Mixture, Result};
use gilo_fit::fit::{FitConfig, Fitter};
use gilo_fit::slicer::VolumeSlicer;
use gilo_raster::render::Backend;
use serde_json::json;
use std::sync::atomic::AtomicBool;

/// The reference volume as a slicer: slice b at `z = (b + ½)/B`, masked to the interior, over
/// the domain's bounding box.
pub fn kernel_slicer(reference: &ReferenceVolume) -> Result<VolumeSlicer> {
    let masks = vec![reference.mask.clone(); reference.slices.len()];
    VolumeSlicer::new(reference.slices.clone(), Some(masks))?.with_domain(reference.bbox)
}

/// Fits the kernel; the result is a kernel with out_dim 2 (x, y) and input z, with the fit's
/// provenance in its metadata. `progress` sees (iteration, PSNR, lobes).
pub fn fit_kernel(
    domain: &crate::domain::Domain,
    reference: &ReferenceVolume,
    config: FitConfig,
    backend: Backend,
    stop: &AtomicBool,
    progress: &mut dyn FnMut(&gilo_fit::fit::Progress),
) -> Result<(Mixture, f64)> {
    let slicer = kernel_slicer(reference)?;
    let mut fitter = Fitter::new(&slicer, config.clone(), backend)?;
    fitter.run(None, stop, progress)?;
    let psnr = fitter.psnr()?;
    let mut kernel = fitter.mixture()?;
    kernel.set_out_dim(Some(2))?;
    kernel.meta.insert(
        "provenance".into(),
        json!({"operation": "poisson kernel fit", "seed": config.seed, "iterations": fitter.state().iteration,
               "psnr_db": psnr, "reference": {"width": reference.width, "height": reference.height,
               "z_bins": reference.z_bins, "walks": reference.walks, "seed": reference.seed}}),
    );
    kernel.meta.insert("domain".into(), json!(domain.to_json()));
    kernel.meta.insert("periodic".into(), json!(reference.periodic));
    Ok((kernel, psnr))
}

/// The domain a fitted kernel was made for (stored in its metadata by [`fit_kernel`]).
pub fn kernel_domain(kernel: &Mixture) -> Result<crate::domain::Domain> {
    let text = kernel.meta.get("domain").and_then(|v| v.as_str()).ok_or_else(|| {
        gilo_core::GiloError::Format("the kernel's metadata has no \"domain\" (fit it with gilo poisson fit)".into())
    })?;
    crate::domain::Domain::from_json_str(text)
}
