//! Stochastic summation (the paper's Eq. 20): an unbiased N-lobe estimate of an apply or a
//! composition instead of all I·J product lobes.
//!
//! Each pair `k` of the exact operation has mass `U_k` (MATH.md §2: `w_i w_j N(m_j; m_i, T)`,
//! per channel). N lobes are drawn independently with `p(k) ∝ a_k = Σ_c |U_k,c|` (summed over
//! the result's channels, so a 1-channel family broadcast to C channels counts C times), and each
//! drawn lobe keeps its exact mean and covariance but gets the weight `U_k / (N p(k))`, so that
//! `E[û] = Σ_k U_k N(·; μ_k, Σ_k) = u` exactly; negative weights stay negative.
//!
//! The draw is N independent weighted reservoirs of size one in a single pass over the pair
//! masses, with no output lobe materialised during the pass. A reservoir last moved when the
//! running total of `a` was `W` holds the threshold `W/v` (`v` uniform in [0, 1)) and moves to the
//! first pair at which the running total `W'` reaches it. It therefore stays put through `W'` with
//! probability `P(v < W/W') = W/W'`, exactly the chance that a size-one reservoir that takes pair
//! `k` with probability `a_k / W_k` keeps its item from `W` to `W'`. A reservoir moves
//! `Σ_k a_k / W_k` times on average (about `1 + ln(W / a_first)`), and a heap over the thresholds
//! finds the due ones, so the pass costs little beyond the I·J mass evaluations. Only the N chosen
//! lobes are then built. The pass is sequential, so one seed gives the same bits on every run.

use crate::error::{GiloError, Result};
use crate::hybrid::{HybridOperator, concat, widen};
use crate::mixture::{Mixture, broadcast_channels};
use crate::ops;
use crate::pairwise::{PairSide, pairwise_lobes, pairwise_masses};
use crate::synthetic::Rng;
use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// The candidate pairs of one exact pairwise operation: its two sides as [`crate::ops`] pairs
/// them, its result's shape, and the channel count its lobes take in the sampled result.
struct Family {
    left: PairSide,
    right: PairSide,
    template: Mixture,
    channels: usize,
}

impl Family {
    fn new((left, right, template): (PairSide, PairSide, Mixture)) -> Self {
        let channels = template.channels();
        Self { left, right, template, channels }
    }

    /// The pairs of [`ops::apply`] (MATH.md §2): kernel `(x; y)` against input `(–; y)`.
    fn apply(kernel: &Mixture, input: &Mixture) -> Result<Self> {
        ops::apply_sides(kernel, input).map(Self::new)
    }

    /// The pairs of [`ops::compose`] (MATH.md §5): K1 `(x; y)` against K2 `(z; y)`.
    fn compose(k1: &Mixture, k2: &Mixture) -> Result<Self> {
        ops::compose_sides(k1, k2).map(Self::new)
    }

    /// The pairs of [`ops::partial_product`] (MATH.md §6; §1 when `coords` is every coordinate):
    /// `a (z; Hz)` against `b (–; Hz)`.
    fn partial_product(a: &Mixture, coords: &[usize], b: &Mixture) -> Result<Self> {
        ops::partial_product_sides(a, coords, b).map(Self::new)
    }
}

/// Sets every family's result channel count to their common broadcast: they become one mixture.
fn share_channels(families: &mut [Family]) -> Result<()> {
    let c = families.iter().try_fold(1, |c, f| broadcast_channels(c, f.template.channels()))?;
    families.iter_mut().for_each(|f| f.channels = c);
    Ok(())
}

/// One reservoir's pair: family, left and right lobe, and its sampling weight `a_k`.
#[derive(Debug, Clone, Copy)]
struct Pick {
    family: usize,
    i: usize,
    j: usize,
    a: f64,
}

/// The outcome of the pass: each reservoir's pair, and `W / N` (`W = Σ_k a_k`), so that a drawn
/// lobe's weight is `U_k / (N p(k)) = (U_k / a_k) · W / N`.
struct Draws {
    picks: Vec<Pick>,
    scale: f64,
}

impl Draws {
    /// Draws `n` pairs with replacement from all pairs of `families`, `p(k) ∝ a_k`, in one pass.
    fn sample(families: &[Family], n: usize, rng: &mut Rng) -> Result<Self> {
        let mut picks = vec![Pick { family: 0, i: 0, j: 0, a: 0.0 }; n];
        // Thresholds are ≥ 0 (or +∞), whose f64 bit patterns order like the values. Every
        // reservoir starts at 0, so the first pair with a_k > 0 fills them all.
        let mut heap: BinaryHeap<Reverse<(u64, usize)>> = (0..n).map(|r| Reverse((0f64.to_bits(), r))).collect();
        let mut total = 0.0f64;
        for (family, f) in families.iter().enumerate() {
            // A 1-channel family broadcast to C channels counts each of its C copies.
            let copies = (f.channels / f.template.channels()) as f64;
            pairwise_masses(&f.left, &f.right, |i, j, u| {
                let a = copies * u.iter().map(|v| v.abs()).sum::<f64>();
                if a == 0.0 {
                    return;
                }
                total += a;
                if !total.is_finite() {
                    return; // a NaN or an overflow, reported after the pass
                }
                while let Some(&Reverse((t, r))) = heap.peek()
                    && f64::from_bits(t) <= total
                {
                    heap.pop();
                    picks[r] = Pick { family, i, j, a };
                    heap.push(Reverse(((total / rng.uniform(0.0, 1.0)).to_bits(), r)));
                }
            })?;
        }
        if !total.is_finite() {
            return Err(GiloError::NonFinite(format!("total pair mass {total}")));
        }
        if total == 0.0 {
            picks.clear();
        }
        Ok(Self { picks, scale: total / n.max(1) as f64 })
    }

    /// The drawn lobes of family `f`, in reservoir order, with weights `U_k / (N p(k))`.
    fn lobes(&self, families: &[Family], f: usize) -> Result<Mixture> {
        let fam = &families[f];
        let chosen: Vec<Pick> = self.picks.iter().filter(|p| p.family == f).copied().collect();
        let pairs: Vec<(usize, usize)> = chosen.iter().map(|p| (p.i, p.j)).collect();
        let mut m = pairwise_lobes(&fam.left, &fam.right, &pairs, &fam.template)?;
        let c = m.channels();
        for (w, p) in m.weights_mut().chunks_exact_mut(c).zip(&chosen) {
            // |U_k,c| ≤ a_k, so the ratio cannot overflow.
            w.iter_mut().for_each(|v| *v = *v / p.a * self.scale);
        }
        widen(m, fam.channels)
    }
}

/// An unbiased `n`-lobe estimate of [`ops::apply`]`(kernel, input)` (MATH.md §2, the paper's
/// Eq. 20): pairs drawn with `p(k) ∝ Σ_c |U_k|`, weights `U_k / (n p(k))`. Empty when every pair
/// mass is 0 or `n = 0`.
pub fn sample_apply(kernel: &Mixture, input: &Mixture, n: usize, rng: &mut Rng) -> Result<Mixture> {
    let families = [Family::apply(kernel, input)?];
    Draws::sample(&families, n, rng)?.lobes(&families, 0)
}

/// An unbiased `n`-lobe estimate of [`ops::compose`]`(k1, k2)` (MATH.md §5, the paper's Eq. 20).
pub fn sample_compose(k1: &Mixture, k2: &Mixture, n: usize, rng: &mut Rng) -> Result<Mixture> {
    let families = [Family::compose(k1, k2)?];
    Draws::sample(&families, n, rng)?.lobes(&families, 0)
}

/// An unbiased `n`-lobe estimate of [`HybridOperator::apply`] (MATH.md §7, the paper's Eq. 20):
/// one reservoir over the `K_off × g` pairs (§2) and the `r × g` pairs (§1) together; the drawn
/// off-part lobes come first.
pub fn sample_hybrid_apply(op: &HybridOperator, g: &Mixture, n: usize, rng: &mut Rng) -> Result<Mixture> {
    let mut families = [Family::apply(op.off(), g)?, Family::partial_product(op.diag(), &[0], g)?];
    share_channels(&mut families)?;
    let draws = Draws::sample(&families, n, rng)?;
    concat(draws.lobes(&families, 0)?, vec![draws.lobes(&families, 1)?])
}

/// An unbiased `n`-lobe estimate of [`HybridOperator::compose`]`(a, b)` (MATH.md §7, the
/// paper's Eq. 20): one reservoir over the pairs of all four product families
/// (`K_off1 ∘ K_off2`, `r1(λo) K_off2`, `K_off1 r2(λi)` into the off-diagonal kernel and `r1 r2`
/// into the diagonal).
pub fn sample_hybrid_compose(
    a: &HybridOperator,
    b: &HybridOperator,
    n: usize,
    rng: &mut Rng,
) -> Result<HybridOperator> {
    let (k1, r1, k2, r2) = (a.off(), a.diag(), b.off(), b.diag());
    let mut families = [
        Family::compose(k1, k2)?,
        Family::partial_product(k2, &[0], r1)?,
        Family::partial_product(k1, &[1], r2)?,
        Family::partial_product(r1, &[0], r2)?,
    ];
    share_channels(&mut families[..3])?;
    let draws = Draws::sample(&families, n, rng)?;
    let off = concat(draws.lobes(&families, 0)?, vec![draws.lobes(&families, 1)?, draws.lobes(&families, 2)?])?;
    HybridOperator::new(off, draws.lobes(&families, 3)?)
}
