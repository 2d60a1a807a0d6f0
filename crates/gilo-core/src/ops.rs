//! The closed-form operations of MATH.md, each a thin front end over [`crate::pairwise`].
//!
//! | operation | MATH.md | left side (free; key) | right side (free; key) |
//! |---|---|---|---|
//! | [`apply`] | §2 | kernel (x; y) | input (–; y) |
//! | [`condition`] | §3 | kernel (x; y) | point mass at y₀ |
//! | [`compose`] | §5 | K1 (x; y) | K2 (z; y) |
//! | [`product`] | §1 | A (z; z) | B (–; z) |
//! | [`partial_product`] | §6 | A (z; Hz) | B (–; Hz) |
//! | [`inner_product`] | ∫A·B | A (–; z) | B (–; z) |

use crate::cull::{CullPolicy, CullStats};
use crate::error::{GiloError, Result};
use crate::mixture::{Mixture, broadcast_channels};
use crate::pairwise::{PairSide, StreamConfig, pairwise_stream, pairwise_total_mass};
use serde_json::json;

/// Options for the streaming forms of [`apply`] and [`compose`].
#[derive(Debug, Clone, Copy)]
pub struct StreamOptions {
    /// The sink receives chunks of at most about this many lobes, so memory stays bounded.
    pub chunk_lobes: usize,
}

impl StreamOptions {
    /// One chunk holding everything: what the collecting forms use, since they hold it all anyway.
    pub const WHOLE: StreamOptions = StreamOptions { chunk_lobes: usize::MAX };
}

impl Default for StreamOptions {
    fn default() -> Self {
        Self { chunk_lobes: StreamConfig::default().chunk_lobes }
    }
}

fn range(a: usize, b: usize) -> Vec<usize> {
    (a..b).collect()
}

fn collect_stream(
    run: impl FnOnce(&mut dyn FnMut(Mixture) -> Result<()>) -> Result<CullStats>,
    mut out: Mixture,
    policy: &CullPolicy,
) -> Result<(Mixture, CullStats)> {
    let mut first = true;
    let stats = run(&mut |chunk| {
        if std::mem::take(&mut first) && out.is_empty() {
            // Take the first chunk as the result's storage instead of copying it.
            let meta = std::mem::take(&mut out.meta);
            out = chunk;
            out.meta = meta;
            Ok(())
        } else {
            out.extend_from(&chunk)
        }
    })?;
    out.meta.insert("cull".into(), stats.to_json(policy));
    Ok((out, stats))
}

/// Applies a kernel to an input mixture (MATH.md §2, the paper's Eq. 11):
/// `u(x) = ∫ K(x, y) g(y) dy`, one output lobe per kept pair, ordered by input lobe then kernel
/// lobe. The culling statistics are also recorded in the output's `meta.cull`.
pub fn apply(kernel: &Mixture, input: &Mixture, policy: &CullPolicy) -> Result<(Mixture, CullStats)> {
    let template = apply_template(kernel, input)?;
    collect_stream(|sink| apply_stream(kernel, input, policy, StreamOptions::WHOLE, sink), template, policy)
}

fn apply_template(kernel: &Mixture, input: &Mixture) -> Result<Mixture> {
    let (nx, ny) = kernel.kernel_split("the applied kernel")?;
    if input.dim() != ny {
        return Err(GiloError::Dimension(format!(
            "kernel has {ny} input coordinates but the input mixture has dim {}",
            input.dim()
        )));
    }
    Mixture::new(nx, broadcast_channels(kernel.channels(), input.channels())?)
}

/// Streaming [`apply`]: output lobes go to `sink` in chunks of bounded size.
pub fn apply_stream(
    kernel: &Mixture,
    input: &Mixture,
    policy: &CullPolicy,
    options: StreamOptions,
    sink: &mut dyn FnMut(Mixture) -> Result<()>,
) -> Result<CullStats> {
    let (left, right, template) = apply_sides(kernel, input)?;
    pairwise_stream(&left, &right, policy, &template, config(options), sink)
}

/// The validated operands of [`apply`] as the pairwise engine pairs them, with the result's
/// shape: kernel `(x; y)` against input `(–; y)`.
pub(crate) fn apply_sides(kernel: &Mixture, input: &Mixture) -> Result<(PairSide, PairSide, Mixture)> {
    let template = apply_template(kernel, input)?;
    kernel.validate()?;
    input.validate()?;
    let (nx, ny) = kernel.kernel_split("the applied kernel")?;
    let left = PairSide::from_mixture(kernel, &range(0, nx), &range(nx, nx + ny));
    let right = PairSide::from_mixture(input, &[], &range(0, ny));
    Ok((left, right, template))
}

fn config(options: StreamOptions) -> StreamConfig {
    StreamConfig { chunk_lobes: options.chunk_lobes.max(1) }
}

fn compose_template(k1: &Mixture, k2: &Mixture) -> Result<Mixture> {
    let (nx, ny) = k1.kernel_split("the first kernel of a composition")?;
    let (ny2, nz) = k2.kernel_split("the second kernel of a composition")?;
    if ny != ny2 {
        return Err(GiloError::Dimension(format!("K1 has {ny} input coordinates but K2 has {ny2} output coordinates")));
    }
    let mut t = Mixture::new(nx + nz, broadcast_channels(k1.channels(), k2.channels())?)?;
    t.set_out_dim(Some(nx))?;
    Ok(t)
}

/// Composes two kernels (MATH.md §5, the paper's Eq. 12): `K12(x, z) = ∫ K1(x, y) K2(y, z) dy`.
///
/// K12 has dim `K1.out_dim + (K2.dim − K2.out_dim)` and out_dim `K1.out_dim`.
pub fn compose(k1: &Mixture, k2: &Mixture, policy: &CullPolicy) -> Result<(Mixture, CullStats)> {
    let template = compose_template(k1, k2)?;
    collect_stream(|sink| compose_stream(k1, k2, policy, StreamOptions::WHOLE, sink), template, policy)
}

/// Streaming [`compose`].
pub fn compose_stream(
    k1: &Mixture,
    k2: &Mixture,
    policy: &CullPolicy,
    options: StreamOptions,
    sink: &mut dyn FnMut(Mixture) -> Result<()>,
) -> Result<CullStats> {
    let (left, right, template) = compose_sides(k1, k2)?;
    pairwise_stream(&left, &right, policy, &template, config(options), sink)
}

/// The validated operands of [`compose`] as the pairwise engine pairs them, with the result's
/// shape: K1 `(x; y)` against K2 `(z; y)`.
pub(crate) fn compose_sides(k1: &Mixture, k2: &Mixture) -> Result<(PairSide, PairSide, Mixture)> {
    let template = compose_template(k1, k2)?;
    k1.validate()?;
    k2.validate()?;
    let (nx, ny) = k1.kernel_split("K1")?;
    let (_, nz) = k2.kernel_split("K2")?;
    let left = PairSide::from_mixture(k1, &range(0, nx), &range(nx, nx + ny));
    let right = PairSide::from_mixture(k2, &range(ny, ny + nz), &range(0, ny));
    Ok((left, right, template))
}

/// Runs an uncull pairing to completion into `template`.
fn pair_all(left: &PairSide, right: &PairSide, template: Mixture) -> Result<Mixture> {
    let policy = CullPolicy::NONE;
    collect_stream(
        |sink| pairwise_stream(left, right, &policy, &template, config(StreamOptions::WHOLE), sink),
        template.clone(),
        &policy,
    )
    .map(|(mut m, _)| {
        m.meta.remove("cull");
        m
    })
}

/// The kernel/mixture split of the coordinates that remain after removing `coords`: the former
/// output coordinates come first, so a kernel stays a kernel when both kinds remain.
fn remaining_out_dim(m: &Mixture, kept: &[usize]) -> Option<usize> {
    let out = m.out_dim()?;
    let n_out = kept.iter().take_while(|&&k| k < out).count();
    let rest_are_inputs = kept[n_out..].iter().all(|&k| k >= out);
    (n_out > 0 && n_out < kept.len() && rest_are_inputs).then_some(n_out)
}

fn check_coords(m: &Mixture, coords: &[usize], what: &str) -> Result<()> {
    let mut seen = [false; crate::linalg::MAX_DIM];
    for &c in coords {
        if c >= m.dim() || seen[c] {
            return Err(GiloError::Dimension(format!(
                "{what}: coordinate {c} is out of range or repeated for a {}-d mixture",
                m.dim()
            )));
        }
        seen[c] = true;
    }
    Ok(())
}

/// Conditions (slices) a mixture at `coords = values` (MATH.md §3):
/// `w N([x; y₀]; μ, Σ) = w N(y₀; μ_y, Σ_yy) · N(x; μ_x + Σ_xy Σ_yy⁻¹ (y₀ − μ_y), Σ_xx − Σ_xy Σ_yy⁻¹ Σ_yx)`.
///
/// The result is over the remaining coordinates in ascending order. It is the `S → 0` limit of
/// [`apply`], computed by the same code path.
pub fn condition_on(m: &Mixture, coords: &[usize], values: &[f64]) -> Result<Mixture> {
    check_coords(m, coords, "condition")?;
    if coords.len() != values.len() || coords.is_empty() || coords.len() >= m.dim() {
        return Err(GiloError::Dimension(format!(
            "condition needs 1..{} coordinates with one value each; got {} coordinates and {} values",
            m.dim(),
            coords.len(),
            values.len()
        )));
    }
    if let Some(v) = values.iter().find(|v| !v.is_finite()) {
        return Err(GiloError::NonFinite(format!("condition value {v}")));
    }
    m.validate()?;
    let free: Vec<usize> = (0..m.dim()).filter(|k| !coords.contains(k)).collect();
    let mut template = Mixture::new(free.len(), m.channels())?;
    template.set_out_dim(remaining_out_dim(m, &free))?;
    let left = PairSide::from_mixture(m, &free, coords);
    pair_all(&left, &PairSide::point(values), template)
}

/// Conditions a kernel at input `y = y0` (MATH.md §3), giving a mixture over the output `x`.
pub fn condition(kernel: &Mixture, y0: &[f64]) -> Result<Mixture> {
    let (nx, ny) = kernel.kernel_split("the conditioned mixture")?;
    condition_on(kernel, &range(nx, nx + ny), y0)
}

/// Marginalises onto the coordinates `keep`, in that order (MATH.md §4):
/// `∫ w N([x; y]; μ, Σ) dy = w N(x; μ_x, Σ_xx)`.
pub fn marginal(m: &Mixture, keep: &[usize]) -> Result<Mixture> {
    check_coords(m, keep, "marginal")?;
    if keep.is_empty() {
        return Err(GiloError::Dimension("marginal needs at least one coordinate to keep".into()));
    }
    let d = m.dim();
    let mut out = Mixture::new(keep.len(), m.channels())?;
    out.set_out_dim(remaining_out_dim(m, keep))?;
    let mut mean = Vec::with_capacity(keep.len());
    let mut cov = Vec::with_capacity(keep.len() * keep.len());
    for lobe in m.lobes() {
        mean.clear();
        cov.clear();
        mean.extend(keep.iter().map(|&k| lobe.mean[k]));
        for &r in keep {
            cov.extend(keep.iter().map(|&c| lobe.cov[r * d + c]));
        }
        out.push_unchecked(lobe.weight, &mean, &cov);
    }
    Ok(out)
}

/// Pointwise product of two mixtures over the same variable (MATH.md §1):
/// `N(z; a, A) N(z; b, B) = N(a; b, A + B) N(z; c, C)`, `C = (A⁻¹ + B⁻¹)⁻¹`, `c = C(A⁻¹a + B⁻¹b)`.
pub fn product(a: &Mixture, b: &Mixture) -> Result<Mixture> {
    if a.dim() != b.dim() {
        return Err(GiloError::Dimension(format!("product of a {}-d and a {}-d mixture", a.dim(), b.dim())));
    }
    partial_product(a, &range(0, a.dim()), b)
}

/// Multiplies a mixture over `z` by a mixture over the coordinates `coords` of `z`
/// (MATH.md §6, a Kalman update): `N(z; μ, Σ) N(Hz; m, s) = N(m; Hμ, HΣHᵀ + s) N(z; μ + G(m − Hμ), Σ − GHΣ)`
/// with `G = ΣHᵀ(HΣHᵀ + s)⁻¹`. The result keeps `a`'s dim and kernel split.
pub fn partial_product(a: &Mixture, coords: &[usize], b: &Mixture) -> Result<Mixture> {
    let (left, right, template) = partial_product_sides(a, coords, b)?;
    pair_all(&left, &right, template)
}

/// The validated operands of [`partial_product`] as the pairwise engine pairs them, with the
/// result's shape: `a (z; Hz)` against `b (–; Hz)`.
pub(crate) fn partial_product_sides(
    a: &Mixture,
    coords: &[usize],
    b: &Mixture,
) -> Result<(PairSide, PairSide, Mixture)> {
    check_coords(a, coords, "partial product")?;
    if b.dim() != coords.len() {
        return Err(GiloError::Dimension(format!(
            "partial product on {} coordinates needs a {}-d factor, got {}-d",
            coords.len(),
            coords.len(),
            b.dim()
        )));
    }
    a.validate()?;
    b.validate()?;
    let mut template = Mixture::new(a.dim(), broadcast_channels(a.channels(), b.channels())?)?;
    template.set_out_dim(a.out_dim())?;
    let left = PairSide::from_mixture(a, &range(0, a.dim()), coords);
    let right = PairSide::from_mixture(b, &[], &range(0, b.dim()));
    Ok((left, right, template))
}

/// The inner product `∫ A(z) B(z) dz = Σ_ij w_i w_j N(μ_i; μ_j, Σ_i + Σ_j)`, per channel.
pub fn inner_product(a: &Mixture, b: &Mixture) -> Result<Vec<f64>> {
    if a.dim() != b.dim() {
        return Err(GiloError::Dimension(format!("inner product of a {}-d and a {}-d mixture", a.dim(), b.dim())));
    }
    a.validate()?;
    b.validate()?;
    let all = range(0, a.dim());
    pairwise_total_mass(&PairSide::from_mixture(a, &[], &all), &PairSide::from_mixture(b, &[], &all))
}

/// Provenance for an operation's output: the gilo version, the operation and its inputs.
pub fn provenance(operation: &str, inputs: &[&str]) -> serde_json::Value {
    json!({
        "tool": format!("gilo {}", env!("CARGO_PKG_VERSION")),
        "operation": operation,
        "inputs": inputs,
    })
}
