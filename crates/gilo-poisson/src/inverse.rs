//! The inverse boundary-value problem (the paper's Fig. 14): with the kernel fixed, optimise the
//! boundary mixture g so that the solve matches a target u. The solve is normalised by the
//! kernel's unit response as [`Solver`](crate::solve::Solver) normalises it (`u = K[g]/m` with m fixed, so the image
//! gradient is divided by m before the splat's backward pass). Its forward model has no
//! boundary layer ([`crate::layer`]): the target is matched by the kernel's own solution. It is linear in g's weights,
//! which start at their least-squares optimum on an even basis of lobes; Adam can then refine every
//! parameter. The solve is differentiable in closed form; for a kernel lobe (w, μx, μy, Σxx, Σxy, σyy) and an input lobe (v, m, s) with
//! `T = σyy + s`, `δ = m − μy`, `a = δ/T`, `N = e^{−δa/2}/√(2πT)` (MATH.md §2 with 1D y):
//!
//! ```text
//! w' = w v N,   μ' = μx + Σxy a,   Σ' = Σxx − Σxy Σxyᵀ / T
//! ∂v = gw' w N
//! ∂δ = −gw' w v N a + gμ'·Σxy / T                         (∂m = ∂δ)
//! ∂T = gw' w v N ½(a² − 1/T) − (gμ'·Σxy) δ/T² + Σxyᵀ G' Σxy / T²   (∂s = ∂T)
//! ```
//!
//! Input lobes are parameterised by (v, m, ρ = ln √s); each meets only the kernel lobes of its
//! span (the curve its mean, modulo 1, lies on; see [`SpanValues`](crate::boundary::SpanValues)),
//! with copies at z ± p_c on a closed span of length p_c. A pair whose z overlap `δa` exceeds [`Z_OVERLAP_CUTOFF`] is skipped: its output
//! weight and every gradient term carry the factor `N`, below `e⁻¹⁸` of its peak there.

use crate::boundary::{Z_OVERLAP_CUTOFF, split_by_span};
use crate::domain::Domain;
use crate::domain::{ZSpan, span_of};
use crate::faces::{FaceBands, PLAIN_LOBE};
use crate::solve::{SolveMethod, SolveSettings, normalise, solve_options, unit_response};
use gilo_core::{GiloError, Mixture, Result, linalg};
use gilo_fit::adam::{Adam, AdamConfig, ParamGroup, Schedule};
use gilo_fit::loss::{ImageShape, LossKind, Mask, loss};
use gilo_image::Image;
use gilo_raster::render::{Backend, render_backward, render_mixture};

/// Settings of the inverse solve.
#[derive(Debug, Clone, Copy)]
pub struct InverseOptions {
    /// Lobes of the boundary mixture (initially spread evenly over z, width 1/lobes, with
    /// least-squares weights).
    pub lobes: usize,
    /// Adam iterations refining every parameter after the least-squares start (0: none).
    pub iterations: usize,
    /// Learning rate of the means and log-widths (weights use it relative to the target's scale);
    /// small, since the start is already the best fit on its basis.
    pub lr: f64,
    /// Backend of the splats.
    pub backend: Backend,
}

impl Default for InverseOptions {
    fn default() -> Self {
        Self { lobes: 64, iterations: 0, lr: 2e-3, backend: Backend::Cpu }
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

/// One kernel-lobe × input-lobe pair of the forward solve, kept for the backward pass.
#[derive(Debug, Clone, Copy)]
struct Pair {
    span: usize,
    kernel: usize,
    input: usize,
    t: f64,
    delta: f64,
    a: f64,
    n: f64,
}

/// A target solution prepared once: the splat options (with the interior patch mask) and the
/// loss mask, for boundary mixtures of `k` lobes.
pub struct InverseProblem<'a> {
    kernel: &'a Mixture,
    target: &'a Image,
    k: usize,
    spans: Vec<ZSpan>,
    /// The kernel's lobes by span ([`split_by_span`]).
    parts: Vec<Mixture>,
    /// The splat id of each lobe of each part ([`FaceBands::lobe_id`]).
    lobe_ids: Vec<Vec<u32>>,
    options: gilo_raster::render::RenderOptions,
    mask: Vec<u8>,
    /// The interior pixels (the same as `mask`), where solves are normalised.
    interior: Vec<bool>,
    /// The kernel's unit response K[1]: solves are normalised as [`Solver`](crate::solve::Solver) does.
    unit: Image,
}

impl<'a> InverseProblem<'a> {
    /// Prepares the problem for boundary mixtures of `k` lobes (solving the kernel's unit
    /// response once).
    pub fn new(kernel: &'a Mixture, domain: &Domain, target: &'a Image, k: usize, backend: Backend) -> Result<Self> {
        Self::check(kernel, target, k)?;
        let size = (target.width, target.height);
        // The same pairs as the forward model below, so the division matches it.
        let pairs = SolveSettings { method: SolveMethod::Pairs, ..SolveSettings::exact(backend) };
        let unit = unit_response(kernel, domain, size, &pairs)?;
        Self::with_unit(kernel, domain, target, k, backend, unit)
    }

    fn check(kernel: &Mixture, target: &Image, k: usize) -> Result<()> {
        if kernel.dim() != 3 || kernel.out_dim() != Some(2) || kernel.channels() != 1 || k == 0 {
            return Err(GiloError::Dimension(
                "the inverse solve needs a 1-channel (x, y | z) kernel and ≥ 1 lobe".into(),
            ));
        }
        if target.channels != 1 {
            return Err(GiloError::Dimension("the target must have one channel".into()));
        }
        Ok(())
    }

    /// [`InverseProblem::new`] with a unit response already solved.
    fn with_unit(
        kernel: &'a Mixture,
        domain: &Domain,
        target: &'a Image,
        k: usize,
        backend: Backend,
        unit: Image,
    ) -> Result<Self> {
        let spans = domain.z_spans();
        let parts = split_by_span(kernel, &spans, 2)?;
        let options = solve_options(kernel, domain, target.width, target.height, &SolveSettings::exact(backend))?;
        let faces = FaceBands::of_kernel(kernel, domain)?;
        let lobe_ids = parts
            .iter()
            .map(|part| part.lobes().map(|l| faces.as_ref().map_or(PLAIN_LOBE, |f| f.lobe_id(l.mean[2]))).collect())
            .collect();
        let grid = domain.grid(target.width, target.height)?;
        let interior = domain.interior(&grid);
        let mask = interior.iter().map(|&b| u8::from(b)).collect();
        Ok(Self { kernel, target, k, spans, parts, lobe_ids, options, mask, interior, unit })
    }

    /// The output mixture of parameters `p = [v | m | ρ]`, pair by pair (z-culled), with the
    /// render options sized for it and the record of each output lobe's pair.
    fn forward(&self, p: &[f64]) -> Result<(Mixture, Vec<Pair>, gilo_raster::render::RenderOptions)> {
        let k = self.k;
        if p.len() != 3 * k {
            return Err(GiloError::Dimension(format!("{} parameters for {k} lobes", p.len())));
        }
        let mut out = Mixture::new(2, 1)?;
        let mut pairs = Vec::new();
        for j in 0..k {
            let (v, s) = (p[j], (2.0 * p[2 * k + j]).exp());
            let span = span_of(&self.spans, p[k + j]);
            for sh in self.spans[span].shifts() {
                let m = p[k + j].rem_euclid(1.0) + sh;
                for (i, l) in self.parts[span].lobes().enumerate() {
                    let c = l.cov;
                    let (sxy, syy) = ([c[2], c[5]], c[8]);
                    let t = syy + s;
                    let delta = m - l.mean[2];
                    let a = delta / t;
                    if delta * a > Z_OVERLAP_CUTOFF {
                        continue;
                    }
                    let n = (-0.5 * delta * a).exp() / (2.0 * std::f64::consts::PI * t).sqrt();
                    let mean = [l.mean[0] + sxy[0] * a, l.mean[1] + sxy[1] * a];
                    let cxy = c[1] - sxy[0] * sxy[1] / t;
                    let cov = [c[0] - sxy[0] * sxy[0] / t, cxy, cxy, c[4] - sxy[1] * sxy[1] / t];
                    out.push(&[l.weight[0] * v * n], &mean, &cov)?;
                    pairs.push(Pair { span, kernel: i, input: j, t, delta, a, n });
                }
            }
        }
        // Each output lobe takes its kernel lobe's id (its face of a slit, or none).
        let mut options = self.options.clone();
        if let Some(m) = options.mask.as_mut() {
            m.patch_ids = pairs.iter().map(|p| self.lobe_ids[p.span][p.kernel]).collect();
        }
        Ok((out, pairs, options))
    }

    /// The (normalised) solve for parameters `p = [v | m | ρ]` (0 outside the domain).
    pub fn render(&self, p: &[f64]) -> Result<Image> {
        let (out, _, options) = self.forward(p)?;
        let mut image = render_mixture(&out, &options)?;
        normalise(&mut image, &self.unit, &self.interior);
        Ok(image)
    }

    /// The forward solve for parameters `p = [v | m | ρ]`, its loss against the target (mean
    /// squared error over the interior) and the gradient with respect to `p`.
    pub fn loss_and_grad(&self, p: &[f64]) -> Result<(f64, Vec<f64>)> {
        let (target, k) = (self.target, self.k);
        let (out, pairs, options) = self.forward(p)?;
        let opts = &options;
        let mut img = render_mixture(&out, opts)?;
        normalise(&mut img, &self.unit, &self.interior);
        let shape = ImageShape { width: target.width as usize, height: target.height as usize, channels: 1 };
        let l = loss(&LossKind::L2, shape, &img.data, &target.data, Some(Mask::U8(&self.mask)))?;
        // u = splat / m with m fixed: ∂L/∂splat = ∂L/∂u / m.
        let mut dimg = Image::from_data(target.width, target.height, 1, l.grad)?;
        normalise(&mut dimg, &self.unit, &self.interior);
        let lg = render_backward(&out, opts, &dimg)?;
        let mut grad = vec![0.0; 3 * k];
        for (o, &Pair { span, kernel: i, input: j, t, delta, a, n }) in pairs.iter().enumerate() {
            let kl = self.parts[span].lobe(i);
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

/// The weights `v` that minimise the interior squared error for the current means and widths
/// of `p`, in closed form: the solve is linear in `v`, `u = Σ_j v_j B_j`, so `v` solves the
/// normal equations `(BᵀB + λI) v = Bᵀt` (Cholesky, with a ridge λ of 10⁻⁹ of the mean
/// diagonal). Each basis image `B_j` is one unit-weight lobe's solve.
fn least_squares_weights(problem: &InverseProblem<'_>, domain: &Domain, p: &mut [f64]) -> Result<()> {
    let k = problem.k;
    let single = InverseProblem::with_unit(
        problem.kernel,
        domain,
        problem.target,
        1,
        problem.options.backend,
        problem.unit.clone(),
    )?;
    let inside: Vec<usize> = problem.mask.iter().enumerate().filter(|(_, m)| **m != 0).map(|(i, _)| i).collect();
    let basis = (0..k)
        .map(|j| {
            let image = single.render(&[1.0, p[k + j], p[2 * k + j]])?;
            Ok(inside.iter().map(|&i| f64::from(image.data[i])).collect::<Vec<f64>>())
        })
        .collect::<Result<Vec<_>>>()?;
    let target: Vec<f64> = inside.iter().map(|&i| f64::from(problem.target.data[i])).collect();
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    let mut gram = vec![0.0; k * k];
    for a in 0..k {
        for b in 0..=a {
            gram[a * k + b] = dot(&basis[a], &basis[b]);
            gram[b * k + a] = gram[a * k + b];
        }
    }
    let mut rhs: Vec<f64> = basis.iter().map(|b| dot(b, &target)).collect();
    if !linalg::ridge_solve_in_place(&mut gram, k, &mut rhs, 1e-9) {
        return Err(GiloError::InvalidArgument("the target does not determine the boundary weights".into()));
    }
    p[..k].copy_from_slice(&rhs);
    Ok(())
}

/// Solves the inverse problem: lobes spread evenly over z, their weights by
/// [`least_squares_weights`], then Adam on every parameter. Returns the best g seen and the loss
/// history (its first entry is the least-squares start).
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
    let problem = InverseProblem::new(kernel, domain, target, k, o.backend)?;
    least_squares_weights(&problem, domain, &mut p)?;
    let schedule = Schedule::ExponentialTo { final_factor: 0.1, steps: o.iterations as u64 };
    let groups = vec![
        ParamGroup::per_lobe("weight", o.lr * scale.max(1e-6), 1, k).with_schedule(schedule),
        ParamGroup::per_lobe("mean", o.lr * 0.25, 1, k).with_schedule(schedule),
        ParamGroup::per_lobe("log_sigma", o.lr, 1, k).with_schedule(schedule),
    ];
    let mut adam = Adam::new(AdamConfig::default(), groups)?;
    let mut history = Vec::with_capacity(o.iterations + 1);
    let mut best = (f64::INFINITY, p.clone());
    for step in 0..=o.iterations {
        let (value, grad) = problem.loss_and_grad(&p)?;
        history.push(value);
        if value < best.0 {
            best = (value, p.clone());
        }
        if step < o.iterations {
            adam.step(&mut p, &grad)?;
        }
    }
    Ok((to_mixture(&best.1, k)?, history))
}
