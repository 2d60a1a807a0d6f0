//! The closed-form estimators (the paper's §6.1, Eq. 17 with every factor a Gaussian mixture),
//! on the fixed-size lobes of `gilo_core::small`:
//!
//! - [`Bwd`] keeps the path's operators and, at each light connection, applies them to the
//!   emission from the light towards the camera, `u = K₁(K₂(⋯ K_k g))`, then `XYZ = ⟨x̄ȳz̄, u⟩`.
//! - [`Fwd`] carries the camera's importance `W = (x̄, ȳ, z̄)`, one Gaussian per lobe with three
//!   weights, through each transpose, `W ← K_kᵀ W` (since `⟨w, K g⟩ = ⟨Kᵀ w, g⟩`), so that a
//!   connection is one inner product `⟨W, g⟩`. It stays 1-d.
//! - [`FwdCompose`] composes the 2-d operators into the path throughput `T = K₁ ∘ ⋯ ∘ K_k`
//!   (the paper's FWD) and applies `T` to each emission.
//!
//! With `Some(n)` lobes, [`Bwd`] and [`Fwd`] use stochastic summation (the paper's Eq. 20): after
//! each operator, `n` lobes drawn with replacement with `p(k) ∝ Σ_c |U_k,c|` and weights
//! `U_k / (n p(k))`, an unbiased estimate of the exact result. [`Bwd`] draws them in one
//! weighted-reservoir pass ([`sample_hybrid_apply_into`]); [`Fwd`]'s importance has three
//! weights per lobe, which that 1-channel pass does not take, so it draws from the `n · |K|`
//! exact lobes (at most a few dozen) through their cumulative masses.

use super::estimator::{MAX_EXACT_LOBES, PathSpectrum, too_many_lobes};
use super::material::{Emission, Material, Observer};
use gilo_core::Result;
use gilo_core::small::{
    CmfLobe, Lobe1, SmallHybrid, hybrid_apply_into, hybrid_apply_transpose_into, hybrid_compose_into, inner3,
    sample_hybrid_apply_into,
};
use gilo_core::synthetic::Rng;

/// Grows `buf` to `n` lobes, or errors past [`MAX_EXACT_LOBES`].
fn room<T: Default + Clone>(buf: &mut Vec<T>, n: usize) -> Result<()> {
    if n > MAX_EXACT_LOBES {
        return Err(too_many_lobes(n));
    }
    if buf.len() < n {
        buf.resize(n, T::default());
    }
    Ok(())
}

/// Backward: the stored chain applied from the light at each connection.
pub struct Bwd<'a> {
    observer: &'a Observer,
    chain: Vec<&'a SmallHybrid>,
    mc: Option<usize>,
    a: Vec<Lobe1>,
    b: Vec<Lobe1>,
}

impl<'a> Bwd<'a> {
    /// Exact (`mc = None`) or with `mc = Some(n)` lobes after each operator.
    pub fn new(observer: &'a Observer, mc: Option<usize>) -> Self {
        Self { observer, chain: Vec::new(), mc, a: Vec::new(), b: Vec::new() }
    }
}

impl<'a> PathSpectrum<'a> for Bwd<'a> {
    fn begin(&mut self, _: &mut Rng) {
        self.chain.clear();
    }

    fn push(&mut self, m: &'a Material, _: &mut Rng) -> Result<bool> {
        self.chain.push(&m.small);
        Ok(true)
    }

    fn connect(&mut self, e: &Emission, rng: &mut Rng) -> Result<[f64; 3]> {
        self.a.clear();
        self.a.extend_from_slice(&e.lobes);
        let mut len = self.a.len();
        for op in self.chain.iter().rev() {
            len = match self.mc {
                Some(n) => {
                    room(&mut self.b, n)?;
                    sample_hybrid_apply_into(op, &self.a[..len], n, rng, &mut self.b)?
                }
                None => {
                    room(&mut self.b, op.output_len(len))?;
                    hybrid_apply_into(op, &self.a[..len], &mut self.b)?
                }
            };
            std::mem::swap(&mut self.a, &mut self.b);
        }
        Ok(inner3(&self.observer.lobes, &self.a[..len]))
    }
}

/// Forward: the 3-weight importance pushed through each transpose.
pub struct Fwd<'a> {
    observer: &'a Observer,
    mc: Option<usize>,
    importance: Vec<CmfLobe>,
    next: Vec<CmfLobe>,
    single: Vec<Lobe1>,
    cumulative: Vec<f64>,
}

impl<'a> Fwd<'a> {
    /// Exact (`mc = None`) or with `mc = Some(n)` lobes after each operator.
    pub fn new(observer: &'a Observer, mc: Option<usize>) -> Self {
        Self { observer, mc, importance: Vec::new(), next: Vec::new(), single: Vec::new(), cumulative: Vec::new() }
    }

    /// Replaces `next` by `n` lobes drawn from it (module docs, Eq. 20).
    fn resample(&mut self, n: usize, rng: &mut Rng) {
        self.cumulative.clear();
        let mut total = 0.0;
        for l in &self.next {
            total += l.weights.iter().map(|w| w.abs()).sum::<f64>();
            self.cumulative.push(total);
        }
        if !(total > 0.0) {
            self.next.clear();
            return;
        }
        self.importance.clear();
        for _ in 0..n {
            let u = rng.uniform(0.0, total);
            let k = self.cumulative.partition_point(|&c| c <= u).min(self.next.len() - 1);
            let l = self.next[k];
            let a = l.weights.iter().map(|w| w.abs()).sum::<f64>();
            let scale = total / (n as f64 * a);
            self.importance.push(CmfLobe { weights: l.weights.map(|w| w * scale), ..l });
        }
        std::mem::swap(&mut self.importance, &mut self.next);
    }
}

impl<'a> PathSpectrum<'a> for Fwd<'a> {
    fn begin(&mut self, _: &mut Rng) {
        self.importance.clear();
        self.importance.extend_from_slice(&self.observer.lobes);
    }

    fn push(&mut self, m: &'a Material, rng: &mut Rng) -> Result<bool> {
        let per = m.small.output_len(1);
        if self.mc.is_none() && self.importance.len().saturating_mul(per) > MAX_EXACT_LOBES {
            return Err(too_many_lobes(self.importance.len().saturating_mul(per)));
        }
        room(&mut self.single, per)?;
        self.next.clear();
        for l in &self.importance {
            let gaussian = [Lobe1 { weight: 1.0, mean: l.mean, var: l.var }];
            let n = hybrid_apply_transpose_into(&m.small, &gaussian, &mut self.single)?;
            self.next.extend(self.single[..n].iter().map(|o| CmfLobe {
                weights: l.weights.map(|w| w * o.weight),
                mean: o.mean,
                var: o.var,
            }));
        }
        if let Some(n) = self.mc {
            self.resample(n, rng);
        }
        std::mem::swap(&mut self.importance, &mut self.next);
        Ok(!self.importance.is_empty())
    }

    fn connect(&mut self, e: &Emission, _: &mut Rng) -> Result<[f64; 3]> {
        Ok(inner3(&self.importance, &e.lobes))
    }
}

/// Forward by composition: the throughput operator `T = K₁ ∘ ⋯ ∘ K_k`.
pub struct FwdCompose<'a> {
    observer: &'a Observer,
    throughput: Option<SmallHybrid>,
    next: SmallHybrid,
    spectrum: Vec<Lobe1>,
}

impl<'a> FwdCompose<'a> {
    /// A state over `observer`.
    pub fn new(observer: &'a Observer) -> Self {
        Self { observer, throughput: None, next: SmallHybrid::default(), spectrum: Vec::new() }
    }
}

impl<'a> PathSpectrum<'a> for FwdCompose<'a> {
    fn begin(&mut self, _: &mut Rng) {
        self.throughput = None;
    }

    fn push(&mut self, m: &'a Material, _: &mut Rng) -> Result<bool> {
        let Some(t) = self.throughput.as_mut() else {
            self.throughput = Some(m.small.clone());
            return Ok(true);
        };
        let (n_off, n_diag) = t.compose_lens(&m.small);
        room(&mut self.next.off, n_off)?;
        room(&mut self.next.diag, n_diag)?;
        let (n_off, n_diag) = hybrid_compose_into(t, &m.small, &mut self.next.off, &mut self.next.diag)?;
        self.next.off.truncate(n_off);
        self.next.diag.truncate(n_diag);
        std::mem::swap(t, &mut self.next);
        Ok(true)
    }

    fn connect(&mut self, e: &Emission, _: &mut Rng) -> Result<[f64; 3]> {
        let Some(t) = &self.throughput else {
            return Ok(inner3(&self.observer.lobes, &e.lobes));
        };
        room(&mut self.spectrum, t.output_len(e.lobes.len()))?;
        let n = hybrid_apply_into(t, &e.lobes, &mut self.spectrum)?;
        Ok(inner3(&self.observer.lobes, &self.spectrum[..n]))
    }
}
