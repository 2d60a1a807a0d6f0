//! The fixed-size path for a spectral path tracer's per-path inner loop (MATH.md §1, §2, §5–§7).
//!
//! Single-channel 1-D spectra ([`Lobe1`]) and 2-D kernel lobes ([`Lobe2`], coordinate 0 the
//! output λo, 1 the input λi) are plain `Copy` structs. Every `*_into` function writes into a
//! caller buffer and returns the number of lobes written; on success it allocates nothing, and
//! it uses no thread pool, culling index or metadata. A buffer that is too short is an
//! [`GiloError::InvalidArgument`], never a panic.
//!
//! Every operation is the one-key-coordinate case of the pair update of `docs/ARCHITECTURE.md`
//! (the general path's `pairwise.rs`), written once here: a left lobe with key marginal
//! `(m_a, K_a)` meets a right lobe `(m_b, K_b)`, `T = K_a + K_b`, `u = (m_b − m_a)/√T`, and
//!
//! ```text
//! mass = w_a w_b N(m_b; m_a, T) = w_a w_b exp(−½(u² + ln 2π)) / √T
//! mean = μ_f + w u,   cov = Σ_ff − w wᵀ,   w = B / √T
//! ```
//!
//! with `B` the free coordinates' cross-covariance with the key (negated for the right side's).
//! The arithmetic is the general path's, operation for operation, so the results agree with
//! [`crate::ops`] to rounding, and pairs come out in the same order (right lobe, then left lobe).
//! A distant pair's mass underflows to exactly 0 with finite moments (MATH.md §8).
//!
//! The functions assume valid lobes (finite values, positive variances, SPD covariances): the
//! conversions from [`Mixture`] check that once, and a pair whose key variance sum `T` is not
//! positive and finite is reported as [`GiloError::NotSpd`].

use crate::error::{GiloError, Result};
use crate::hybrid::HybridOperator;
use crate::linalg::LN_2PI;
use crate::mixture::Mixture;
use crate::synthetic::Rng;

/// A single-channel 1-D lobe `w N(λ; μ, σ²)` (MATH.md, Convention; `var` is σ²).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Lobe1 {
    /// The lobe's mass `w` (may be negative).
    pub weight: f64,
    /// Mean μ.
    pub mean: f64,
    /// Variance σ² > 0.
    pub var: f64,
}

/// A single-channel 2-D kernel lobe `w N([λo; λi]; μ, Σ)` with `cov = [Σ00, Σ01, Σ11]`;
/// coordinate 0 is the output λo and 1 the input λi (MATH.md, Convention).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Lobe2 {
    /// The lobe's mass `w` (may be negative).
    pub weight: f64,
    /// Mean `[μo, μi]`.
    pub mean: [f64; 2],
    /// The SPD covariance `[Σ00, Σ01, Σ11]`.
    pub cov: [f64; 3],
}

/// A 1-D lobe with three weights `[w_x, w_y, w_z]` on one Gaussian `N(λ; μ, σ²)`: colour-matching
/// functions `x̄, ȳ, z̄` fitted on shared lobes, for [`inner3`] (MATH.md §7, Colour).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CmfLobe {
    /// The masses for `x̄, ȳ, z̄`.
    pub weights: [f64; 3],
    /// Mean μ.
    pub mean: f64,
    /// Variance σ² > 0.
    pub var: f64,
}

impl Lobe1 {
    /// `(μ, σ²)`.
    fn marginal(&self) -> (f64, f64) {
        (self.mean, self.var)
    }
}

impl Lobe2 {
    /// The covariance as a full symmetric 2×2 matrix.
    fn full_cov(&self) -> [[f64; 2]; 2] {
        let [a, b, c] = self.cov;
        [[a, b], [b, c]]
    }

    /// The marginal `(μ_c, Σ_cc)` of coordinate `c` (MATH.md §4).
    fn marginal(&self, c: usize) -> (f64, f64) {
        (self.mean[c], self.full_cov()[c][c])
    }
}

/// The spectral hybrid operator `K(λo, λi) = K_off(λo, λi) + r(λi) δ(λo − λi)` (MATH.md §7) as
/// plain lobes: built once from the general form, then reused for every path.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SmallHybrid {
    /// The off-diagonal kernel `K_off`.
    pub off: Vec<Lobe2>,
    /// The diagonal `r(λ)`.
    pub diag: Vec<Lobe1>,
}

impl SmallHybrid {
    /// The operator `K_off + r δ` (MATH.md §7) from a 2-d, 1-channel kernel `off` (out_dim 1) and
    /// a 1-d, 1-channel `diag`, checking that every lobe is finite and SPD.
    pub fn from_parts(off: &Mixture, diag: &Mixture) -> Result<Self> {
        let mut s = Self::default();
        lobes2_from_kernel(off, &mut s.off)?;
        lobes1_from_mixture(diag, &mut s.diag)?;
        Ok(s)
    }

    /// The same operator `K_off + r δ` (MATH.md §7) as a 1-channel [`HybridOperator`] (see
    /// [`SmallHybrid::from_parts`]).
    pub fn from_operator(op: &HybridOperator) -> Result<Self> {
        Self::from_parts(op.off(), op.diag())
    }

    /// The general form `(K_off, r)` of `K_off + r δ` (MATH.md §7): a 2-d kernel with out_dim 1
    /// and a 1-d mixture.
    pub fn to_parts(&self) -> Result<(Mixture, Mixture)> {
        Ok((kernel_from_lobes2(&self.off)?, mixture_from_lobes1(&self.diag)?))
    }

    /// Lobes of `K g` and of `Kᵀ w` (MATH.md §7) for an input of `input_len` lobes:
    /// `(|K_off| + |r|) · input_len`, saturating at `usize::MAX`.
    pub fn output_len(&self, input_len: usize) -> usize {
        self.apply_count(input_len).unwrap_or(usize::MAX)
    }

    /// Lobes of `self ∘ inner` (MATH.md §7), `(off, diag) = (|K1||K2| + |r1||K2| + |K1||r2|, |r1||r2|)`,
    /// each saturating at `usize::MAX`.
    pub fn compose_lens(&self, inner: &SmallHybrid) -> (usize, usize) {
        let off = self.compose_off_count(inner).unwrap_or(usize::MAX);
        (off, self.diag.len().saturating_mul(inner.diag.len()))
    }

    /// [`SmallHybrid::output_len`], `None` on overflow.
    fn apply_count(&self, input_len: usize) -> Option<usize> {
        self.off.len().checked_add(self.diag.len())?.checked_mul(input_len)
    }

    /// The off-diagonal count of [`SmallHybrid::compose_lens`], `None` on overflow.
    fn compose_off_count(&self, inner: &SmallHybrid) -> Option<usize> {
        let (k1, r1, k2, r2) = (self.off.len(), self.diag.len(), inner.off.len(), inner.diag.len());
        k1.checked_mul(k2)?.checked_add(r1.checked_mul(k2)?)?.checked_add(k1.checked_mul(r2)?)
    }
}

/// Rejects a mixture that is not `dim`-d with `out_dim` and `channels`, then checks it is finite
/// and SPD.
fn check_small(m: &Mixture, dim: usize, out_dim: Option<usize>, channels: usize, what: &str) -> Result<()> {
    if m.channels() != channels {
        return Err(GiloError::Channels(m.channels(), channels));
    }
    if m.dim() != dim || m.out_dim() != out_dim {
        return Err(GiloError::Dimension(format!(
            "{what} must be {dim}-d with out_dim {out_dim:?}; got {}-d with out_dim {:?}",
            m.dim(),
            m.out_dim()
        )));
    }
    m.validate()
}

/// Replaces `out` with the lobes of a 1-d, 1-channel mixture `Σ w N(λ; μ, σ²)` (checked finite
/// and SPD); `out`'s allocation is reused.
pub fn lobes1_from_mixture(m: &Mixture, out: &mut Vec<Lobe1>) -> Result<()> {
    check_small(m, 1, None, 1, "a spectrum")?;
    out.clear();
    out.extend(m.lobes().map(|l| Lobe1 { weight: l.weight[0], mean: l.mean[0], var: l.cov[0] }));
    Ok(())
}

/// The 1-d, 1-channel mixture `Σ w N(λ; μ, σ²)` of `lobes`.
pub fn mixture_from_lobes1(lobes: &[Lobe1]) -> Result<Mixture> {
    let mut m = Mixture::new(1, 1)?;
    for l in lobes {
        m.push(&[l.weight], &[l.mean], &[l.var])?;
    }
    Ok(m)
}

/// Replaces `out` with the lobes of a 2-d, 1-channel kernel with out_dim 1 (checked finite and
/// SPD; `Σ01` is the mean of the two stored off-diagonal entries); `out`'s allocation is reused.
pub fn lobes2_from_kernel(m: &Mixture, out: &mut Vec<Lobe2>) -> Result<()> {
    check_small(m, 2, Some(1), 1, "a spectral kernel")?;
    out.clear();
    out.extend(m.lobes().map(|l| Lobe2 {
        weight: l.weight[0],
        mean: [l.mean[0], l.mean[1]],
        cov: [l.cov[0], 0.5 * (l.cov[1] + l.cov[2]), l.cov[3]],
    }));
    Ok(())
}

/// The 2-d, 1-channel kernel (out_dim 1) `Σ w N([λo; λi]; μ, Σ)` of `lobes`.
pub fn kernel_from_lobes2(lobes: &[Lobe2]) -> Result<Mixture> {
    let mut m = Mixture::new_kernel(2, 1, 1)?;
    for l in lobes {
        m.push(&[l.weight], &l.mean, l.full_cov().as_flattened())?;
    }
    Ok(m)
}

/// One pair over a single key coordinate: `√T`, the whitened residual `u = (m_b − m_a)/√T` and
/// `N(m_b; m_a, T) = exp(−½(u² + ln 2π)) / √T` with `T = K_a + K_b` (module docs, MATH.md §2).
///
/// It is built in two stages, [`KeyPair::whiten`] then [`KeyPair::finish`], so that a batch of
/// pairs can make its calls to `exp` back to back.
#[derive(Debug, Clone, Copy, Default)]
struct KeyPair {
    sqrt_t: f64,
    u: f64,
    /// The exponent `−½(u² + ln 2π)` until [`KeyPair::finish`], then the density.
    density: f64,
}

impl KeyPair {
    /// `√T`, `u` and the exponent for key marginals `(m_a, K_a)` and `(m_b, K_b)`; `None` when
    /// `T` is not positive and finite.
    #[inline(always)]
    fn whiten((ma, ka): (f64, f64), (mb, kb): (f64, f64)) -> Option<Self> {
        let t = ka + kb;
        if !(t > 0.0 && t.is_finite()) {
            return None;
        }
        let sqrt_t = t.sqrt();
        let u = (mb - ma) / sqrt_t;
        Some(Self { sqrt_t, u, density: -0.5 * (u * u + LN_2PI) })
    }

    /// Turns the exponent into the density `exp(−½(u² + ln 2π)) / √T`. `√T ≥ √(smallest
    /// subnormal) ≈ 2e-162` and the exponent is ≤ −½ ln 2π, so the quotient is finite, and a
    /// distant pair underflows to exactly 0 (MATH.md §8).
    #[inline(always)]
    fn finish(&mut self) {
        self.density = self.density.exp() / self.sqrt_t;
    }

    /// [`KeyPair::whiten`] then [`KeyPair::finish`].
    #[inline(always)]
    fn new(a: (f64, f64), b: (f64, f64)) -> Option<Self> {
        let mut kp = Self::whiten(a, b)?;
        kp.finish();
        Some(kp)
    }

    /// Conditions `N` free coordinates on the key: `mean += w u`, `cov −= w wᵀ` with
    /// `w = cross / √T`, writing both triangles (symmetric).
    #[inline(always)]
    fn update<const N: usize>(&self, cross: [f64; N], mean: &mut [f64; N], cov: &mut [[f64; N]; N]) {
        let w = cross.map(|b| b / self.sqrt_t);
        for r in 0..N {
            mean[r] += w[r] * self.u;
            for c in 0..=r {
                let v = cov[r][c] - w[r] * w[c];
                cov[r][c] = v;
                cov[c][r] = v;
            }
        }
    }

    /// A 1-D output lobe of mass `weight` from one free coordinate `(mean, var)` with key
    /// cross-covariance `cross`.
    #[inline(always)]
    fn lobe1(&self, weight: f64, mean: f64, var: f64, cross: f64) -> Lobe1 {
        let (mut m, mut c) = ([mean], [[var]]);
        self.update([cross], &mut m, &mut c);
        Lobe1 { weight, mean: m[0], var: c[0][0] }
    }

    /// A 2-D output lobe of mass `weight` from free coordinates `(mean, cov)` with key
    /// cross-covariances `cross`.
    #[inline(always)]
    fn lobe2(&self, weight: f64, mut mean: [f64; 2], mut cov: [[f64; 2]; 2], cross: [f64; 2]) -> Lobe2 {
        self.update(cross, &mut mean, &mut cov);
        Lobe2 { weight, mean, cov: [cov[0][0], cov[1][0], cov[1][1]] }
    }
}

/// A lobe's mass `w`.
trait Weighted {
    fn weight(&self) -> f64;
}

impl Weighted for Lobe1 {
    fn weight(&self) -> f64 {
        self.weight
    }
}

impl Weighted for Lobe2 {
    fn weight(&self) -> f64 {
        self.weight
    }
}

/// One closed form as a split into key and free coordinates (the table in [`crate::ops`]).
trait PairOp {
    type L: Weighted;
    type R: Weighted;
    type O;
    /// The left lobe's key marginal `(m_a, K_a)`.
    fn key_l(l: &Self::L) -> (f64, f64);
    /// The right lobe's key marginal `(m_b, K_b)`.
    fn key_r(r: &Self::R) -> (f64, f64);
    /// The output lobe of mass `weight` from the pair.
    fn build(kp: &KeyPair, weight: f64, l: &Self::L, r: &Self::R) -> Self::O;

    /// The pair's mass `w_a w_b N(m_b; m_a, T)` from its finished key factor.
    #[inline(always)]
    fn mass(kp: &KeyPair, l: &Self::L, r: &Self::R) -> f64 {
        l.weight() * r.weight() * kp.density
    }

    /// The output lobe of one pair; `index` names the left lobe in the error.
    #[inline(always)]
    fn pair(l: &Self::L, r: &Self::R, index: usize) -> Result<Self::O> {
        let kp = KeyPair::new(Self::key_l(l), Self::key_r(r)).ok_or_else(|| not_spd(index))?;
        Ok(Self::build(&kp, Self::mass(&kp, l, r), l, r))
    }

    /// The output lobe of pair `k` in [`for_each_batch`] order (`k < |left| · |right|`).
    fn pair_at(left: &[Self::L], right: &[Self::R], k: usize) -> Result<Self::O> {
        let (j, i) = (k / left.len(), k % left.len());
        Self::pair(&left[i], &right[j], i)
    }
}

/// §2: a kernel integrated over its coordinate `KEY` against a spectrum there, keeping the other
/// one: `KEY = 1` applies `K` (over λi), `KEY = 0` applies `Kᵀ` (over λo).
struct Integrate<const KEY: usize>;
/// `∫ K(λo, λi) g(λi) dλi`.
type Apply = Integrate<1>;
/// `∫ K(λo, λi) w(λo) dλo`.
type Transpose = Integrate<0>;
/// §1: spectrum `(λ; λ)` times a spectrum over λ.
struct Product;
/// §5: `K1 (λo; λ)` against `K2 (λi; λ)`.
struct Compose;
/// §6: kernel `(λo, λi; coordinate C)` times a spectrum over that coordinate.
struct PartialProduct<const C: usize>;

impl<const KEY: usize> PairOp for Integrate<KEY> {
    type L = Lobe2;
    type R = Lobe1;
    type O = Lobe1;
    fn key_l(k: &Lobe2) -> (f64, f64) {
        k.marginal(KEY)
    }
    fn key_r(g: &Lobe1) -> (f64, f64) {
        g.marginal()
    }
    fn build(kp: &KeyPair, weight: f64, k: &Lobe2, _: &Lobe1) -> Lobe1 {
        let (free, cov) = (1 - KEY, k.full_cov());
        kp.lobe1(weight, k.mean[free], cov[free][free], cov[free][KEY])
    }
}

impl PairOp for Product {
    type L = Lobe1;
    type R = Lobe1;
    type O = Lobe1;
    fn key_l(a: &Lobe1) -> (f64, f64) {
        a.marginal()
    }
    fn key_r(b: &Lobe1) -> (f64, f64) {
        b.marginal()
    }
    fn build(kp: &KeyPair, weight: f64, a: &Lobe1, _: &Lobe1) -> Lobe1 {
        kp.lobe1(weight, a.mean, a.var, a.var)
    }
}

impl PairOp for Compose {
    type L = Lobe2;
    type R = Lobe2;
    type O = Lobe2;
    fn key_l(k1: &Lobe2) -> (f64, f64) {
        k1.marginal(1)
    }
    fn key_r(k2: &Lobe2) -> (f64, f64) {
        k2.marginal(0)
    }
    fn build(kp: &KeyPair, weight: f64, k1: &Lobe2, k2: &Lobe2) -> Lobe2 {
        let cov = [[k1.cov[0], 0.0], [0.0, k2.cov[2]]];
        kp.lobe2(weight, [k1.mean[0], k2.mean[1]], cov, [k1.cov[1], -k2.cov[1]])
    }
}

impl<const C: usize> PairOp for PartialProduct<C> {
    type L = Lobe2;
    type R = Lobe1;
    type O = Lobe2;
    fn key_l(k: &Lobe2) -> (f64, f64) {
        k.marginal(C)
    }
    fn key_r(b: &Lobe1) -> (f64, f64) {
        b.marginal()
    }
    fn build(kp: &KeyPair, weight: f64, k: &Lobe2, _: &Lobe1) -> Lobe2 {
        let cov = k.full_cov();
        kp.lobe2(weight, k.mean, cov, [cov[0][C], cov[1][C]])
    }
}

/// The error for a pair whose key variance sum `T` is not positive and finite (`index` names
/// the left lobe).
fn not_spd(index: usize) -> GiloError {
    GiloError::NotSpd { index, why: "the sum of the key variances is not positive and finite".into() }
}

/// `left · right`, or an error when it exceeds `have`.
fn needed(left: usize, right: usize, have: usize, what: &str) -> Result<usize> {
    check_room(left.checked_mul(right), have, what)
}

/// `need`, or an error when it is unknown (overflow) or exceeds `have`.
fn check_room(need: Option<usize>, have: usize, what: &str) -> Result<usize> {
    match need {
        Some(n) if n <= have => Ok(n),
        _ => Err(GiloError::InvalidArgument(format!(
            "{what}: the output buffer holds {have} lobes but {} are needed",
            need.map_or_else(|| "more than usize::MAX".to_string(), |n| n.to_string())
        ))),
    }
}

/// Left lobes per batch in [`for_each_batch`].
const BATCH: usize = 8;

/// Visits every pair of `left` and `right` in the general path's order (right lobe outer, left
/// lobe inner) as batches of up to [`BATCH`] left lobes against one right lobe, with key
/// marginals from `key_l` and `key_r`: `visit(first, left_lobes, right_lobe, key_pairs)`, `first`
/// the batch's first pair index. The batch's `exp` calls run back to back, between the stages of
/// [`KeyPair`].
#[inline(always)]
fn for_each_batch<L, R>(
    left: &[L],
    right: &[R],
    key_l: impl Fn(&L) -> (f64, f64),
    key_r: impl Fn(&R) -> (f64, f64),
    mut visit: impl FnMut(usize, &[L], &R, &[KeyPair]),
) -> Result<()> {
    let mut kps = [KeyPair::default(); BATCH];
    for (j, r) in right.iter().enumerate() {
        let kr = key_r(r);
        for (c, ls) in left.chunks(BATCH).enumerate() {
            for (i, (kp, l)) in kps.iter_mut().zip(ls).enumerate() {
                *kp = KeyPair::whiten(key_l(l), kr).ok_or_else(|| not_spd(c * BATCH + i))?;
            }
            let kps = &mut kps[..ls.len()];
            kps.iter_mut().for_each(KeyPair::finish);
            visit(j * left.len() + c * BATCH, ls, r, kps);
        }
    }
    Ok(())
}

/// [`for_each_batch`] over the pairs of `P`.
#[inline(always)]
fn for_each_pair_batch<P: PairOp>(
    left: &[P::L],
    right: &[P::R],
    visit: impl FnMut(usize, &[P::L], &P::R, &[KeyPair]),
) -> Result<()> {
    for_each_batch(left, right, P::key_l, P::key_r, visit)
}

/// Writes every pair of `P` into `out` in [`for_each_batch`] order; `out` must hold exactly
/// `|left| · |right|` lobes.
#[inline(always)]
fn pairs_into<P: PairOp>(left: &[P::L], right: &[P::R], out: &mut [P::O]) -> Result<()> {
    for_each_pair_batch::<P>(left, right, |first, ls, r, kps| {
        for ((o, kp), l) in out[first..first + ls.len()].iter_mut().zip(kps).zip(ls) {
            *o = P::build(kp, P::mass(kp, l, r), l, r);
        }
    })
}

/// [`pairs_into`] after checking that `out` has room; returns the lobe count.
fn pair_all_into<P: PairOp>(left: &[P::L], right: &[P::R], out: &mut [P::O], what: &str) -> Result<usize> {
    let n = needed(left.len(), right.len(), out.len(), what)?;
    pairs_into::<P>(left, right, &mut out[..n])?;
    Ok(n)
}

/// Applies a kernel to a spectrum (MATH.md §2 with `n_x = n_y = 1`):
/// `∫ w N([λo; λ]; μ, Σ) v N(λ; m, s) dλ = w v N(m; μi, T) N(λo; μo + Σ01 (m − μi)/T, Σ00 − Σ01²/T)`,
/// `T = Σ11 + s`. Writes `|kernel| · |input|` lobes, input lobe outer, like [`crate::ops::apply`].
pub fn apply_into(kernel: &[Lobe2], input: &[Lobe1], out: &mut [Lobe1]) -> Result<usize> {
    pair_all_into::<Apply>(kernel, input, out, "apply_into")
}

/// Applies the transpose of a kernel, integrating over the output coordinate λo (MATH.md §2 with
/// the roles of the coordinates swapped): `∫ K(λo, λi) w(λo) dλo`, one lobe over λi per pair with
/// `T = Σ00 + s`, mean `μi + Σ01 (m − μo)/T` and variance `Σ11 − Σ01²/T`; `w` lobe outer.
pub fn apply_transpose_into(kernel: &[Lobe2], w: &[Lobe1], out: &mut [Lobe1]) -> Result<usize> {
    pair_all_into::<Transpose>(kernel, w, out, "apply_transpose_into")
}

/// The product of two spectra (MATH.md §1): `N(λ; a, A) N(λ; b, B) = N(a; b, A + B) N(λ; c, C)`,
/// `c = a + A (b − a)/(A + B)`, `C = A − A²/(A + B)`; `b` lobe outer, like [`crate::ops::product`].
pub fn product_into(a: &[Lobe1], b: &[Lobe1], out: &mut [Lobe1]) -> Result<usize> {
    pair_all_into::<Product>(a, b, out, "product_into")
}

/// Applies the hybrid operator (MATH.md §7): `u(λ) = ∫ K_off(λ, λ') g(λ') dλ' + r(λ) g(λ)`.
/// Writes the `|K_off| · |g|` lobes of [`apply_into`], then the `|r| · |g|` of
/// [`product_into`]`(r, g)`: [`SmallHybrid::output_len`] in all.
pub fn hybrid_apply_into(op: &SmallHybrid, input: &[Lobe1], out: &mut [Lobe1]) -> Result<usize> {
    hybrid_pairs_into::<Apply>(op, input, out, "hybrid_apply_into")
}

/// Applies the hybrid operator's transpose (MATH.md §7):
/// `(Kᵀ w)(λ) = ∫ K_off(λ', λ) w(λ') dλ' + r(λ) w(λ)`.
/// Writes the lobes of [`apply_transpose_into`], then those of [`product_into`]`(r, w)`.
pub fn hybrid_apply_transpose_into(op: &SmallHybrid, w: &[Lobe1], out: &mut [Lobe1]) -> Result<usize> {
    hybrid_pairs_into::<Transpose>(op, w, out, "hybrid_apply_transpose_into")
}

/// The off-diagonal pairs of `Off` followed by the diagonal product `r · input`.
fn hybrid_pairs_into<Off: PairOp<L = Lobe2, R = Lobe1, O = Lobe1>>(
    op: &SmallHybrid,
    input: &[Lobe1],
    out: &mut [Lobe1],
    what: &str,
) -> Result<usize> {
    let n = check_room(op.apply_count(input.len()), out.len(), what)?;
    let (off, diag) = out[..n].split_at_mut(op.off.len() * input.len());
    pairs_into::<Off>(&op.off, input, off)?;
    pairs_into::<Product>(&op.diag, input, diag)?;
    Ok(n)
}

/// Composes two hybrid operators, `a ∘ b` (MATH.md §7): the diagonal `r_a r_b` (§1, `r_b` lobe
/// outer) into `diag`, and into `off`, in this order, `K_a ∘ K_b` (§5), `r_a(λo) K_b(λo, λi)`
/// (§6 on coordinate 0) and `K_a(λo, λi) r_b(λi)` (§6 on coordinate 1). Returns the lobe counts
/// `(off, diag)` of [`SmallHybrid::compose_lens`].
pub fn hybrid_compose_into(
    a: &SmallHybrid,
    b: &SmallHybrid,
    off: &mut [Lobe2],
    diag: &mut [Lobe1],
) -> Result<(usize, usize)> {
    let n_off = check_room(a.compose_off_count(b), off.len(), "hybrid_compose_into (off-diagonal)")?;
    let n_diag = needed(a.diag.len(), b.diag.len(), diag.len(), "hybrid_compose_into (diagonal)")?;
    let (kk, rest) = off[..n_off].split_at_mut(a.off.len() * b.off.len());
    let (rk, kr) = rest.split_at_mut(a.diag.len() * b.off.len());
    pairs_into::<Compose>(&a.off, &b.off, kk)?;
    pairs_into::<PartialProduct<0>>(&b.off, &a.diag, rk)?;
    pairs_into::<PartialProduct<1>>(&a.off, &b.diag, kr)?;
    pairs_into::<Product>(&a.diag, &b.diag, &mut diag[..n_diag])?;
    Ok((n_off, n_diag))
}

/// `Σ_j Σ_i W(a_i) w_j N(μ_i; μ_j, σ_i² + σ_j²)` for `C` weights per left lobe, summed per right
/// lobe and then in right-lobe order, as [`crate::ops::inner_product`] does; NaN when a pair's
/// variance sum is not positive and finite.
#[inline(always)]
fn inner_weighted<const C: usize, A>(
    a: &[A],
    b: &[Lobe1],
    key: impl Fn(&A) -> (f64, f64),
    weights: impl Fn(&A) -> [f64; C],
) -> [f64; C] {
    let (mut total, mut part) = ([0.0; C], [0.0; C]);
    let summed = for_each_batch(a, b, key, Lobe1::marginal, |first, ls, r, kps| {
        for (l, kp) in ls.iter().zip(kps) {
            for (p, wc) in part.iter_mut().zip(weights(l)) {
                *p += wc * r.weight * kp.density;
            }
        }
        if (first + ls.len()) % a.len() == 0 {
            // The last batch of right lobe `r`.
            for (t, p) in total.iter_mut().zip(std::mem::replace(&mut part, [0.0; C])) {
                *t += p;
            }
        }
    });
    if summed.is_err() { [f64::NAN; C] } else { total }
}

/// The inner product `∫ a(λ) b(λ) dλ = Σ_i Σ_j w_i w_j N(μ_i; μ_j, σ_i² + σ_j²)` (MATH.md §7,
/// Colour). A pair whose variance sum is not positive and finite gives NaN.
pub fn inner(a: &[Lobe1], b: &[Lobe1]) -> f64 {
    inner_weighted(a, b, Lobe1::marginal, |l| [l.weight])[0]
}

/// The colour `[X, Y, Z] = ∫ [x̄, ȳ, z̄](λ) u(λ) dλ` (MATH.md §7, Colour) for colour-matching
/// functions on shared lobes: one density per pair serves all three weights. A pair whose
/// variance sum is not positive and finite gives NaN.
pub fn inner3(cmf: &[CmfLobe], u: &[Lobe1]) -> [f64; 3] {
    inner_weighted(cmf, u, |l| (l.mean, l.var), |l| l.weights)
}

/// Replaces `out` with the lobes of a 1-d, 3-channel mixture (channels `x̄, ȳ, z̄`; checked finite
/// and SPD); `out`'s allocation is reused.
pub fn cmf_lobes_from_mixture(m: &Mixture, out: &mut Vec<CmfLobe>) -> Result<()> {
    check_small(m, 1, None, 3, "colour-matching functions")?;
    out.clear();
    out.extend(m.lobes().map(|l| CmfLobe {
        weights: [l.weight[0], l.weight[1], l.weight[2]],
        mean: l.mean[0],
        var: l.cov[0],
    }));
    Ok(())
}

/// `n` weighted reservoirs of size one (with replacement), kept in the caller's output buffer
/// during the pass over the pair masses: a slot's `weight` holds its threshold τ and its `mean`
/// the index of its pair.
///
/// This is the exponential-jump form of [`crate::stochastic`], step for step (so one seed gives
/// the same draws): after taking a pair at running total `W` a reservoir waits for the total to
/// reach `τ = W / v`, `v ~ U[0, 1)`; that happens at pair `m` with probability `a_m / W_m`, so
/// a reservoir ends on pair `k` with probability `a_k / W_total`. Reservoirs whose thresholds a
/// pair reaches are served smallest threshold first, ties by index.
struct Reservoirs<'a> {
    slots: &'a mut [Lobe1],
    /// The reservoir with the smallest threshold (the lowest index among equals).
    next: usize,
    /// The running total `W` of `a_k = |U_k|`.
    total: f64,
}

impl<'a> Reservoirs<'a> {
    /// Empty reservoirs (threshold 0, so the first pair of positive mass fills them all); `slots`
    /// must not be empty.
    fn new(slots: &'a mut [Lobe1]) -> Self {
        slots.fill(Lobe1::default());
        Self { slots, next: 0, total: 0.0 }
    }

    /// Offers pair `k` of sampling weight `a = |U_k|`.
    #[inline(always)]
    fn offer(&mut self, k: usize, a: f64, rng: &mut Rng) {
        if a == 0.0 {
            return;
        }
        self.total += a;
        // A non-finite total is reported after the pass (and would never pass a threshold of ∞).
        if !self.total.is_finite() {
            return;
        }
        while self.slots[self.next].weight <= self.total {
            let slot = &mut self.slots[self.next];
            slot.weight = self.total / rng.uniform(0.0, 1.0);
            slot.mean = k as f64;
            // Thresholds are in (0, ∞], never NaN, so `<` orders them; the first minimum wins.
            self.next =
                (1..self.slots.len()).fold(0, |m, s| if self.slots[s].weight < self.slots[m].weight { s } else { m });
        }
    }

    /// Offers every pair of `P`, numbered from `first` in the order of [`pairs_into`].
    fn offer_all<P: PairOp>(&mut self, left: &[P::L], right: &[P::R], first: usize, rng: &mut Rng) -> Result<()> {
        for_each_pair_batch::<P>(left, right, |k0, ls, r, kps| {
            for (k, (kp, l)) in (k0..).zip(kps.iter().zip(ls)) {
                self.offer(first + k, P::mass(kp, l, r).abs(), rng);
            }
        })
    }
}

/// Stochastic summation of the hybrid apply (the paper's Eq. 20): `n` pairs drawn with
/// replacement from the [`hybrid_apply_into`] pairs with `p(k) = |U_k| / Σ|U|` (`U_k` the pair's
/// mass), each written with weight `U_k / (n p(k)) = sign(U_k) Σ|U| / n`, so the expectation is
/// the full apply. One pass over the pair masses chooses all `n` pairs (weighted reservoir
/// sampling); only the chosen lobes are built. Writes `n` lobes, the drawn off-diagonal ones
/// first, each part in reservoir order, or none when every mass is 0: the lobes of
/// [`crate::stochastic::sample_hybrid_apply`] for the same generator state.
pub fn sample_hybrid_apply_into(
    op: &SmallHybrid,
    input: &[Lobe1],
    n: usize,
    rng: &mut Rng,
    out: &mut [Lobe1],
) -> Result<usize> {
    check_room(Some(n), out.len(), "sample_hybrid_apply_into")?;
    // Reservoirs hold pair indices as f64, exact below 2^53.
    if op.apply_count(input.len()).is_none_or(|pairs| pairs > 1 << 53) {
        return Err(GiloError::InvalidArgument("sample_hybrid_apply_into: more than 2^53 pairs".into()));
    }
    if n == 0 {
        return Ok(0);
    }
    let n_off = op.off.len() * input.len();
    let mut res = Reservoirs::new(&mut out[..n]);
    res.offer_all::<Apply>(&op.off, input, 0, rng)?;
    res.offer_all::<Product>(&op.diag, input, n_off, rng)?;
    let total = res.total;
    if total == 0.0 {
        return Ok(0);
    }
    if !total.is_finite() {
        return Err(GiloError::NonFinite(format!("sample_hybrid_apply_into: total pair mass {total}")));
    }
    // Order the draws off-diagonal first, each part in reservoir order, through a distinct key.
    let slots = &mut out[..n];
    for (s, slot) in slots.iter_mut().enumerate() {
        slot.var = if (slot.mean as usize) < n_off { s } else { n + s } as f64;
    }
    slots.sort_unstable_by(|x, y| x.var.total_cmp(&y.var));
    let weight = total / n as f64;
    for slot in slots {
        let k = slot.mean as usize;
        let lobe =
            if k < n_off { Apply::pair_at(&op.off, input, k)? } else { Product::pair_at(&op.diag, input, k - n_off)? };
        *slot = Lobe1 { weight: weight.copysign(lobe.weight), ..lobe };
    }
    Ok(n)
}
