//! The runtime solve (the paper's Fig. 8): boundary values as a 1D mixture, the kernel applied in
//! closed form with culling (MATH.md §2), and the output mixture splatted with the interior mask.

use crate::boundary::{SpanValues, split_by_span};
use crate::domain::Domain;
use gilo_core::{CullPolicy, CullStats, Mixture, Result, ops};
use gilo_image::{Image, MaskImage};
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

/// Solves for boundary values `g`: `u = Σ_c K_c[g_c]`, span by span (one per boundary curve):
/// the kernel lobes of span `c` (by their z mean, [`split_by_span`]) meet only the lobes of `g`
/// on that span, with their copies at `z ± p_c` on a closed span ([`SpanValues::input_for`]).
/// The output holds every span's lobes, and the culling statistics summed over the spans (also
/// in its `meta.cull`).
pub fn solve(
    kernel: &Mixture,
    g: &Mixture,
    domain: &Domain,
    (width, height): (u32, u32),
    policy: &CullPolicy,
    backend: Backend,
) -> Result<Solution> {
    let spans = domain.z_spans();
    let values = SpanValues::new(g, &spans)?;
    let (nx, _) = kernel.kernel_split("the Poisson kernel")?;
    let t0 = Instant::now();
    let mut output = Mixture::new(nx, kernel.channels().max(g.channels()))?;
    let mut stats: Option<CullStats> = None;
    for (c, part) in split_by_span(kernel, &spans, nx)?.iter().enumerate() {
        let (out, more) = ops::apply(part, &values.input_for(c, part)?, policy)?;
        output.extend_from(&out)?;
        match stats.as_mut() {
            Some(total) => add_stats(total, &more),
            None => stats = Some(more),
        }
    }
    let stats = stats.ok_or_else(|| gilo_core::GiloError::InvalidArgument("the domain has no curve".into()))?;
    output.meta.insert("cull".into(), stats.to_json(policy));
    let t1 = Instant::now();
    let options = solve_options(domain, width, height, output.len(), backend)?;
    let image = render_mixture(&output, &options)?;
    let seconds = (t1.duration_since(t0).as_secs_f64(), t1.elapsed().as_secs_f64());
    Ok(Solution { image, output, stats, seconds })
}

/// Adds the counts and dropped masses of `more` to `total`.
fn add_stats(total: &mut CullStats, more: &CullStats) {
    total.pairs_total += more.pairs_total;
    total.pairs_evaluated += more.pairs_evaluated;
    total.pairs_kept += more.pairs_kept;
    for (a, b) in total.dropped_mass_exact.iter_mut().zip(&more.dropped_mass_exact) {
        *a += b;
    }
    for (a, b) in total.dropped_mass_bound.iter_mut().zip(&more.dropped_mass_bound) {
        *a += b;
    }
}
