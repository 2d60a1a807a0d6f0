//! The closed-form estimators (the paper's §6.1, Eq. 17 with every factor a Gaussian mixture),
//! on the fixed-size lobes of `gilo_core::small`:
//!
//! - [`Bwd`] keeps the path's operators and, at each light connection, applies them to the
//!   emission from the light towards the camera, `u = K₁(K₂(⋯ K_k g))`, then `XYZ = ⟨x̄ȳz̄, u⟩`.
//! - [`FwdTranspose`] carries the camera's importance `W_c = c̄` (c = x, y, z: each CMF's own lobes)
//!   through each transpose, `W_c ← K_kᵀ W_c` (since `⟨w, K g⟩ = ⟨Kᵀ w, g⟩`), so that a
//!   connection is three inner products `⟨W_c, g⟩`. It stays 1-d.
//! - [`FwdCompose`] composes the 2-d operators into the path throughput `T = K₁ ∘ ⋯ ∘ K_k`
//!   (the paper's FWD) and applies `T` to each emission.
//!
//! With `Some(n)` lobes, [`Bwd`] and [`FwdTranspose`] use stochastic summation (the paper's Eq. 20): after
//! each operator, `n` lobes drawn with replacement with `p(k) ∝ |U_k|` and weights
//! `U_k / (n p(k))`, an unbiased estimate of the exact result, in one weighted-reservoir pass
//! ([`sample_hybrid_apply_into`]). [`FwdTranspose`] draws `n` per colour channel: drawing `n` from the
//! three channels' lobes together leaves most paths with one or two channels only, and its
//! mean ΔE₀₀ on the direct scene (32×32, 2 s each) was 2.1 against BWD-MC's 0.36. A stochastic
//! *composition* (`T ← n lobes of T ∘ K`, the paper's FWD + MC) was tried and left out: its
//! connections apply `T` to the emission and integrate all CMF lobes, and on the GI scene
//! (32×32, 5 s) it reached 241 spp and rel MSE 6.2e-3 against fwd-mc's 317 spp / 5.1e-3 and
//! bwd-mc's 393 / 3.4e-3.

use super::estimator::{MAX_EXACT_LOBES, PathSpectrum, too_many_lobes};
use super::material::{Emission, Material, Observer};
use gilo_core::Result;
use gilo_core::small::{
    Lobe1, SmallHybrid, hybrid_apply_into, hybrid_apply_transpose_into, hybrid_compose_into, inner, inner3,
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

/// Forward: the importance of each colour channel pushed through each transpose.
pub struct FwdTranspose<'a> {
    observer: &'a Observer,
    mc: Option<usize>,
    importance: [Vec<Lobe1>; 3],
    next: Vec<Lobe1>,
}

impl<'a> FwdTranspose<'a> {
    /// Exact (`mc = None`) or with `mc = Some(n)` lobes per channel after each operator.
    pub fn new(observer: &'a Observer, mc: Option<usize>) -> Self {
        Self { observer, mc, importance: Default::default(), next: Vec::new() }
    }
}

impl<'a> PathSpectrum<'a> for FwdTranspose<'a> {
    fn begin(&mut self, _: &mut Rng) {
        for (c, w) in self.importance.iter_mut().enumerate() {
            w.clear();
            w.extend(self.observer.lobes.iter().filter(|l| l.weights[c] != 0.0).map(|l| Lobe1 {
                weight: l.weights[c],
                mean: l.mean,
                var: l.var,
            }));
        }
    }

    fn push(&mut self, m: &'a Material, rng: &mut Rng) -> Result<bool> {
        for w in &mut self.importance {
            let n = match self.mc {
                Some(n) => {
                    room(&mut self.next, n)?;
                    sample_hybrid_apply_into(&m.transposed, w, n, rng, &mut self.next)?
                }
                None => {
                    room(&mut self.next, m.small.output_len(w.len()))?;
                    hybrid_apply_transpose_into(&m.small, w, &mut self.next)?
                }
            };
            w.clear();
            w.extend_from_slice(&self.next[..n]);
        }
        Ok(self.importance.iter().any(|w| !w.is_empty()))
    }

    fn connect(&mut self, e: &Emission, _: &mut Rng) -> Result<[f64; 3]> {
        Ok(self.importance.each_ref().map(|w| inner(w, &e.lobes)))
    }
}

/// Forward by composition: the throughput operator `T = K₁ ∘ ⋯ ∘ K_k`.
pub struct FwdCompose<'a> {
    observer: &'a Observer,
    /// False until the first vertex (T is the identity).
    started: bool,
    throughput: SmallHybrid,
    next: SmallHybrid,
    spectrum: Vec<Lobe1>,
}

impl<'a> FwdCompose<'a> {
    /// A state over `observer`.
    pub fn new(observer: &'a Observer) -> Self {
        let (throughput, next) = (SmallHybrid::default(), SmallHybrid::default());
        Self { observer, started: false, throughput, next, spectrum: Vec::new() }
    }
}

impl<'a> PathSpectrum<'a> for FwdCompose<'a> {
    fn begin(&mut self, _: &mut Rng) {
        self.started = false;
    }

    fn push(&mut self, m: &'a Material, _: &mut Rng) -> Result<bool> {
        if !self.started {
            self.throughput.off.clone_from(&m.small.off);
            self.throughput.diag.clone_from(&m.small.diag);
            self.started = true;
            return Ok(true);
        }
        let t = &self.throughput;
        let (n_off, n_diag) = t.compose_lens(&m.small);
        room(&mut self.next.off, n_off)?;
        room(&mut self.next.diag, n_diag)?;
        let (n_off, n_diag) = hybrid_compose_into(t, &m.small, &mut self.next.off, &mut self.next.diag)?;
        self.next.off.truncate(n_off);
        self.next.diag.truncate(n_diag);
        std::mem::swap(&mut self.throughput, &mut self.next);
        Ok(true)
    }

    fn connect(&mut self, e: &Emission, _: &mut Rng) -> Result<[f64; 3]> {
        if !self.started {
            return Ok(inner3(&self.observer.lobes, &e.lobes));
        }
        let t = &self.throughput;
        room(&mut self.spectrum, t.output_len(e.lobes.len()))?;
        let n = hybrid_apply_into(t, &e.lobes, &mut self.spectrum)?;
        Ok(inner3(&self.observer.lobes, &self.spectrum[..n]))
    }
}
