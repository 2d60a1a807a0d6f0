//! The inverse boundary-value problem (the paper's Fig. 14): with the kernel fixed, optimise the
//! boundary mixture g so that the solve matches a target u. The solve is differentiable in closed
//! form; for a kernel lobe (w, μx, μy, Σxx, Σxy, σyy) and an input lobe (v, m, s) with
//! `T = σyy + s`, `δ = m − μy`, `a = δ/T`, `N = e^{−δa/2}/√(2πT)` (MATH.md §2 with 1D y):
//!
//! ```text
//! w' = w v N,   μ' = μx + Σxy a,   Σ' = Σxx − Σxy Σxyᵀ / T
//! ∂v = gw' w N
//! ∂δ = −gw' w v N a + gμ'·Σxy / T                         (∂m = ∂δ)
//! ∂T = gw' w v N ½(a² − 1/T) − (gμ'·Σxy) δ/T² + Σxyᵀ G' Σxy / T²   (∂s = ∂T)
//! ```
//!
//! Input lobes are parameterised by (v, m, ρ = ln √s); on closed boundaries each acts with copies
//! at z ± 1.

use crate::domain::Domain;
use crate::solve::solve_options;
use gilo_core::{GiloError, Mixture, Result};
use gilo_fit::adam::{Adam, AdamConfig, ParamGroup, Schedule};
use gilo_fit::loss::{ImageShape, LossKind, Mask, loss};
use gilo_raster::image::Image;
use gilo_raster::render::{Backend, render_backward, render_mixture};

/// Settings of the inverse solve.
#[derive(Debug, Clone, Copy)]
pub struct InverseOptions {
    /// Lobes of the boundary mixture (initially spread evenly over z with zero weight).
    pub lobes: usize,
    /// Adam iterations.
    pub iterations: usize,
    /// Learning rate of the means and log-widths (weights use it relative to the target's scale).
    pub lr: f64,
    /// Backend of the splats.
    pub backend: Backend,
}

impl Default for InverseOptions {
    fn default() -> Self {
        Self { lobes: 24, iterations: 300, lr: 2e-2, backend: Backend::Cpu }
    }
}

/// The boundary parameters `[v | m | ρ]`, K each.
fn to_mixture(p: &[f64], k: usize) -> Result<Mixture> {
    let mut g = Mixture::new(1, 1)?;
    for j in 0..k {
        g.push(&[p[j]], &[p[k + j]], &[(2.0 * p[2 * k + j]).exp()])?;
    }
    Ok(g)
}

/// A target solution prepared once: the splat options (with the interior patch mask) and the
/// loss mask, for boundary mixtures of `k` lobes.
pub struct InverseProblem<'a> {
    kernel: &'a Mixture,
    target: &'a Image,
    k: usize,
    shifts: &'static [f64],
    options: gilo_raster::render::RenderOptions,
    mask: Vec<u8>,
}

impl<'a> InverseProblem<'a> {
    /// Prepares the problem for boundary mixtures of `k` lobes.
    pub fn new(kernel: &'a Mixture, domain: &Domain, target: &'a Image, k: usize, backend: Backend) -> Result<Self> {
        if kernel.dim() != 3 || kernel.out_dim() != Some(2) || kernel.channels() != 1 || k == 0 {
            return Err(GiloError::Dimension(
                "the inverse solve needs a 1-channel (x, y | z) kernel and ≥ 1 lobe".into(),
            ));
        }
        if target.channels != 1 {
            return Err(GiloError::Dimension("the target must have one channel".into()));
        }
        let shifts: &'static [f64] = if domain.is_periodic() { &[0.0, -1.0, 1.0] } else { &[0.0] };
        let lobes = k * shifts.len() * kernel.len();
        let options = solve_options(domain, target.width, target.height, lobes, backend)?;
        let grid = domain.grid(target.width, target.height)?;
        let mask = domain.interior(&grid).into_iter().map(u8::from).collect();
        Ok(Self { kernel, target, k, shifts, options, mask })
    }

    /// The forward solve for parameters `p = [v | m | ρ]`, its loss against the target (mean
    /// squared error over the interior) and the gradient with respect to `p`.
    pub fn loss_and_grad(&self, p: &[f64]) -> Result<(f64, Vec<f64>)> {
        let (kernel, target, k, shifts) = (self.kernel, self.target, self.k, self.shifts);
        if p.len() != 3 * k {
            return Err(GiloError::Dimension(format!("{} parameters for {k} lobes", p.len())));
        }
        // Forward, pair by pair, recording which input lobe each output lobe came from.
        let mut out = Mixture::new(2, 1)?;
        let mut pairs = Vec::new();
        for j in 0..k {
            let (v, s) = (p[j], (2.0 * p[2 * k + j]).exp());
            for &sh in shifts {
                let m = p[k + j] + sh;
                for (i, l) in kernel.lobes().enumerate() {
                    let c = l.cov;
                    let (sxy, syy) = ([c[2], c[5]], c[8]);
                    let t = syy + s;
                    let delta = m - l.mean[2];
                    let a = delta / t;
                    let n = (-0.5 * delta * a).exp() / (2.0 * std::f64::consts::PI * t).sqrt();
                    let mean = [l.mean[0] + sxy[0] * a, l.mean[1] + sxy[1] * a];
                    let cxy = c[1] - sxy[0] * sxy[1] / t;
                    let cov = [c[0] - sxy[0] * sxy[0] / t, cxy, cxy, c[4] - sxy[1] * sxy[1] / t];
                    out.push(&[l.weight[0] * v * n], &mean, &cov)?;
                    pairs.push((i, j, t, delta, a, n));
                }
            }
        }
        let opts = &self.options;
        let img = render_mixture(&out, opts)?;
        let shape = ImageShape { width: target.width as usize, height: target.height as usize, channels: 1 };
        let l = loss(&LossKind::L2, shape, &img.data, &target.data, Some(Mask::U8(&self.mask)))?;
        let dimg = Image::from_data(target.width, target.height, 1, l.grad)?;
        let lg = render_backward(&out, opts, &dimg)?;
        let mut grad = vec![0.0; 3 * k];
        for (o, &(i, j, t, delta, a, n)) in pairs.iter().enumerate() {
            let kl = kernel.lobe(i);
            let (w, c) = (kl.weight[0], kl.cov);
            let sxy = [c[2], c[5]];
            let (v, s) = (p[j], (2.0 * p[2 * k + j]).exp());
            let gw = lg.weight[o];
            let gmu = [lg.mean[2 * o], lg.mean[2 * o + 1]];
            let gc = &lg.cov[4 * o..4 * o + 4];
            let gmu_sxy = gmu[0] * sxy[0] + gmu[1] * sxy[1];
            let sgs = sxy[0] * (gc[0] * sxy[0] + gc[1] * sxy[1]) + sxy[1] * (gc[2] * sxy[0] + gc[3] * sxy[1]);
            let d_delta = -gw * w * v * n * a + gmu_sxy / t;
            let d_t = gw * w * v * n * 0.5 * (a * a - 1.0 / t) - gmu_sxy * delta / (t * t) + sgs / (t * t);
            grad[j] += gw * w * n;
            grad[k + j] += d_delta;
            grad[2 * k + j] += d_t * 2.0 * s;
        }
        Ok((l.value, grad))
    }
}

/// Solves the inverse problem from an even, zero-weight start; returns g and the loss history.
pub fn solve_inverse(
    kernel: &Mixture,
    domain: &Domain,
    target: &Image,
    o: &InverseOptions,
) -> Result<(Mixture, Vec<f64>)> {
    let k = o.lobes.max(1);
    let scale = target.data.iter().fold(0.0f32, |m, v| m.max(v.abs())) as f64;
    let mut p = vec![0.0; 3 * k];
    for j in 0..k {
        p[k + j] = (j as f64 + 0.5) / k as f64;
        p[2 * k + j] = (1.0 / k as f64).ln();
    }
    let schedule = Schedule::ExponentialTo { final_factor: 0.1, steps: o.iterations as u64 };
    let groups = vec![
        ParamGroup::per_lobe("weight", o.lr * scale.max(1e-6), 1, k).with_schedule(schedule),
        ParamGroup::per_lobe("mean", o.lr * 0.25, 1, k).with_schedule(schedule),
        ParamGroup::per_lobe("log_sigma", o.lr, 1, k).with_schedule(schedule),
    ];
    let mut adam = Adam::new(AdamConfig::default(), groups)?;
    let problem = InverseProblem::new(kernel, domain, target, k, o.backend)?;
    let mut history = Vec::with_capacity(o.iterations);
    for _ in 0..o.iterations {
        let (value, grad) = problem.loss_and_grad(&p)?;
        history.push(value);
        adam.step(&mut p, &grad)?;
    }
    Ok((to_mixture(&p, k)?, history))
}
