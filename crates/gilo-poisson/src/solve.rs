//! The runtime solve (the paper's Fig. 8): boundary values as a 1D mixture, the kernel applied in
//! closed form with culling (MATH.md §2), and the output mixture splatted with the interior mask.

use crate::boundary::wrap_periodic;
use crate::domain::Domain;
use gilo_core::{CullPolicy, CullStats, Mixture, Result, ops};
use gilo_raster::image::{Image, MaskImage};
use gilo_raster::render::{Backend, PatchMask, RenderOptions, render_mixture};
use std::time::Instant;

/// A solve's image and its measurements.
#[derive(Debug, Clone)]
pub struct Solution {
    /// u over the domain's bounding box (0 outside the domain).
    pub image: Image,
    /// The 2D output mixture.
    pub output: Mixture,
    /// Culling statistics of the apply.
    pub stats: CullStats,
    /// Seconds spent in apply and in splatting.
    pub seconds: (f64, f64),
}

/// The render options of a solve: the bounding box, and a patch mask that keeps the interior.
pub fn solve_options(
    domain: &Domain,
    width: u32,
    height: u32,
    lobes: usize,
    backend: Backend,
) -> Result<RenderOptions> {
    let grid = domain.grid(width, height)?;
    let ids = domain.interior(&grid).into_iter().map(u32::from).collect();
    let mut o = RenderOptions::new(width, height, domain.bbox());
    o.backend = backend;
    o.mask = Some(PatchMask { mask: MaskImage { width, height, ids }, patch_ids: vec![1; lobes] });
    Ok(o)
}

/// Solves for boundary values `g`: `u = K[g]`, wrapping `g` periodically on closed boundaries.
pub fn solve(
    kernel: &Mixture,
    g: &Mixture,
    domain: &Domain,
    (width, height): (u32, u32),
    policy: &CullPolicy,
    backend: Backend,
) -> Result<Solution> {
    let input = if domain.is_periodic() { wrap_periodic(g, kernel)? } else { g.clone() };
    let t0 = Instant::now();
    let (output, stats) = ops::apply(kernel, &input, policy)?;
    let t1 = Instant::now();
    let options = solve_options(domain, width, height, output.len(), backend)?;
    let image = render_mixture(&output, &options)?;
    let seconds = (t1.duration_since(t0).as_secs_f64(), t1.elapsed().as_secs_f64());
    Ok(Solution { image, output, stats, seconds })
}
