//! The spectral hybrid operator (MATH.md §7, the paper's Eq. 19):
//! `K(λo, λi) = K_off(λo, λi) + r(λi) δ(λo − λi)`, a 2-d off-diagonal kernel (fluorescence:
//! light absorbed at λi and re-emitted at λo) plus a 1-d diagonal `r` (plain reflectance).
//!
//! Every operation is exact and reduces to [`crate::ops`]: apply is §2 plus a §1 product,
//! composition is §5 plus two §6 partial products plus a §1 product, so the family is closed
//! under composition. The colour integral of MATH.md §7, `X = ∫ x̄(λ) u(λ) dλ`, is
//! [`ops::inner_product`]`(cmf, u)`: a 3-channel 1-d CMF mixture against a 1-channel spectrum
//! broadcasts to the three values `(X, Y, Z)`, and an empty `u` gives zeros. Camera-side
//! importance goes the other way through [`HybridOperator::apply_transpose`], since
//! `⟨w, K g⟩ = ⟨Kᵀ w, g⟩`.

use crate::cull::CullPolicy;
use crate::error::{GiloError, Result};
use crate::mixture::{Mixture, broadcast_channels};
use crate::ops;
use serde_json::{Map, Value};

/// `K(λo, λi) = K_off(λo, λi) + r(λi) δ(λo − λi)` (MATH.md §7, the paper's Eq. 19).
///
/// `off` is a 2-d kernel over `(λo, λi)` (out_dim 1), `diag` the 1-d mixture `r(λ)`; either may
/// be empty. Both are validated (finite, SPD) on construction and their channel counts are
/// broadcastable, so every method can rely on that.
#[derive(Debug, Clone, PartialEq)]
pub struct HybridOperator {
    off: Mixture,
    diag: Mixture,
    /// Free-form metadata (provenance, ...).
    pub meta: Map<String, Value>,
}

impl HybridOperator {
    /// An operator from its off-diagonal kernel `K_off(λo, λi)` (2-d, out_dim 1: coordinate 0 is
    /// λo, coordinate 1 is λi) and its diagonal `r(λ)` (1-d), with broadcastable channel counts.
    pub fn new(off: Mixture, diag: Mixture) -> Result<Self> {
        if off.dim() != 2 || off.out_dim() != Some(1) {
            return Err(GiloError::Dimension(format!(
                "the off-diagonal part must be a 2-d kernel over (λo, λi) with out_dim 1, got dim {} and out_dim {:?}",
                off.dim(),
                off.out_dim()
            )));
        }
        if diag.dim() != 1 {
            return Err(GiloError::Dimension(format!("the diagonal part must be 1-d, got dim {}", diag.dim())));
        }
        broadcast_channels(off.channels(), diag.channels())?;
        off.validate().map_err(|e| in_part(e, "off"))?;
        diag.validate().map_err(|e| in_part(e, "diag"))?;
        Ok(Self { off, diag, meta: Map::new() })
    }

    /// The zero operator with `channels` weights per lobe (both parts empty).
    pub fn empty(channels: usize) -> Result<Self> {
        Self::new(Mixture::new_kernel(2, 1, channels)?, Mixture::new(1, channels)?)
    }

    /// A non-fluorescent operator `r(λi) δ(λo − λi)`: a diagonal only, the empty `K_off`.
    pub fn identity_like(r: Mixture) -> Result<Self> {
        Self::new(Mixture::new_kernel(2, 1, r.channels())?, r)
    }

    /// The off-diagonal kernel `K_off(λo, λi)`.
    pub fn off(&self) -> &Mixture {
        &self.off
    }

    /// The diagonal `r(λ)`.
    pub fn diag(&self) -> &Mixture {
        &self.diag
    }

    /// The operator's channel count: the broadcast of its two parts'.
    pub fn channels(&self) -> usize {
        // Validated broadcastable: equal, or one of them is 1.
        self.off.channels().max(self.diag.channels())
    }

    /// The memory measure: `5 + C` floats per off-diagonal lobe (mean 2, symmetric covariance 3)
    /// and `2 + C` per diagonal lobe.
    pub fn float_count(&self) -> usize {
        self.off.len() * (5 + self.off.channels()) + self.diag.len() * (2 + self.diag.channels())
    }

    /// Applies the operator to a spectrum (MATH.md §7):
    /// `u(λ) = ∫ K_off(λ, λ') g(λ') dλ' + r(λ) g(λ)`, the first term by §2 and the second by §1.
    ///
    /// `g` is 1-d and so is the result: the off-part lobes (input lobe, then kernel lobe), then the
    /// diagonal-part lobes, with the broadcast channel count.
    pub fn apply(&self, g: &Mixture) -> Result<Mixture> {
        let (through_off, _) = ops::apply(&self.off, g, &CullPolicy::NONE)?;
        concat(through_off, vec![ops::product(&self.diag, g)?])
    }

    /// Applies the transposed operator (importance pushed from the camera side):
    /// `v(λi) = ∫ K_off(λo, λi) w(λo) dλo + r(λi) w(λi)`, so that `⟨w, K g⟩ = ⟨Kᵀ w, g⟩`.
    pub fn apply_transpose(&self, w: &Mixture) -> Result<Mixture> {
        self.transpose().apply(w)
    }

    /// The transpose `Kᵀ(λo, λi) = K(λi, λo)`: `K_off` with its two coordinates swapped (means
    /// and covariances permuted); the diagonal `r δ` is symmetric and stays.
    pub fn transpose(&self) -> HybridOperator {
        let off = &self.off;
        let (mut means, mut covs) = (Vec::with_capacity(off.means().len()), Vec::with_capacity(off.covs().len()));
        for lobe in off.lobes() {
            means.extend([lobe.mean[1], lobe.mean[0]]);
            covs.extend([lobe.cov[3], lobe.cov[2], lobe.cov[1], lobe.cov[0]]);
        }
        let mut swapped = off.with_storage(off.weights().to_vec(), means, covs);
        swapped.meta = off.meta.clone();
        HybridOperator { off: swapped, diag: self.diag.clone(), meta: self.meta.clone() }
    }

    /// The composition `(self ∘ inner)[g] = self[inner[g]]` (MATH.md §7): with
    /// `self = K_off1 + r1 δ` and `inner = K_off2 + r2 δ`, the diagonal is `r1 r2` (§1) and the
    /// off-diagonal kernel is `K_off1 ∘ K_off2` (§5), then `r1(λo) K_off2(λo, λi)` (§6 on
    /// coordinate 0), then `K_off1(λo, λi) r2(λi)` (§6 on coordinate 1), in that lobe order.
    pub fn compose(&self, inner: &HybridOperator) -> Result<HybridOperator> {
        let (k1, r1, k2, r2) = (&self.off, &self.diag, &inner.off, &inner.diag);
        let (k12, _) = ops::compose(k1, k2, &CullPolicy::NONE)?;
        let off = concat(k12, vec![ops::partial_product(k2, &[0], r1)?, ops::partial_product(k1, &[1], r2)?])?;
        HybridOperator::new(off, ops::product(r1, r2)?)
    }
}

/// Names the part (`off` or `diag`) of a hybrid operator that an error came from, keeping the
/// error's kind.
pub(crate) fn in_part(e: GiloError, part: &str) -> GiloError {
    match e {
        GiloError::NotSpd { index, why } => GiloError::NotSpd { index, why: format!("{part}: {why}") },
        GiloError::NonFinite(s) => GiloError::NonFinite(format!("{part}: {s}")),
        GiloError::Dimension(s) => GiloError::Dimension(format!("{part}: {s}")),
        GiloError::Format(s) => GiloError::Format(format!("{part}: {s}")),
        other => other,
    }
}

/// `m` with `channels` weights per lobe: a 1-channel mixture's weight is repeated (the
/// broadcast of [`broadcast_channels`]); a mixture that already has `channels` is returned as is.
pub(crate) fn widen(m: Mixture, channels: usize) -> Result<Mixture> {
    if m.channels() == channels {
        return Ok(m);
    }
    if m.channels() != 1 {
        return Err(GiloError::Channels(m.channels(), channels));
    }
    let mut wide = Mixture::new(m.dim(), channels)?;
    wide.set_out_dim(m.out_dim())?;
    let mut weight = vec![0.0; channels];
    for lobe in m.lobes() {
        weight.fill(lobe.weight[0]);
        wide.push_unchecked(&weight, lobe.mean, lobe.cov);
    }
    Ok(wide)
}

/// The sum of mixtures over the same coordinates as one mixture, `first`'s lobes then each of
/// `rest`'s, widened to their common channel count; the result carries no metadata.
pub(crate) fn concat(first: Mixture, rest: Vec<Mixture>) -> Result<Mixture> {
    let channels = rest.iter().try_fold(first.channels(), |c, m| broadcast_channels(c, m.channels()))?;
    let mut out = widen(first, channels)?;
    out.meta.clear();
    for m in rest {
        out.extend_from(&widen(m, channels)?)?;
    }
    Ok(out)
}
