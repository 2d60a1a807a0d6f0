//! The high-level entry points: render a 2D mixture to an [`Image`], and back-propagate an image
//! gradient to the lobes, on the GPU or the CPU with one meaning.
//!
//! Pixel `(i, j)` gets `Σ_k w_k N(p_ij; μ_k, Σ_k + F) · s_k(q)` (F the filter's variance, s the
//! taper of [`crate::cutoff`]), and with a patch mask only lobes the mask value at that pixel
//! admits contribute: those whose id equals it, or, for ids with [`ANY_BIT`], share a bit with it
//! ([`mask_admits`]).

use crate::cpu::{self, ForwardStats};
use crate::gpu::{self, Availability, GpuContext};
use crate::grad::LobeGrads;
use crate::lobe;
use crate::options::Job;
/// The options of these entry points (defined in [`crate::options`]).
pub use crate::options::{ANY_BIT, Backend, PatchMask, RenderOptions, Tuning, mask_admits};
use crate::tiles::TileGrid;
use gilo_core::{GiloError, Mixture, Result};
use gilo_image::{Filter, Frame, Image};
use std::sync::Arc;
use std::time::Instant;

/// What a render did.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderReport {
    /// The backend that ran ("cpu" or "gpu").
    pub backend: &'static str,
    /// Adapter name for GPU runs, SIMD level for CPU runs.
    pub device: String,
    /// Work counters.
    pub stats: ForwardStats,
    /// Wall time in seconds (preparation included).
    pub seconds: f64,
}

enum Engine {
    Cpu,
    Gpu(Arc<GpuContext>),
}

fn engine(backend: Backend) -> Result<Engine> {
    match backend {
        Backend::Cpu => Ok(Engine::Cpu),
        Backend::Gpu => match gpu::context() {
            Availability::Ready(ctx) => Ok(Engine::Gpu(ctx)),
            Availability::Unavailable(why) => Err(gpu::gpu_error(why)),
        },
        Backend::Auto => match gpu::context() {
            Availability::Ready(ctx) if !ctx.is_software() => Ok(Engine::Gpu(ctx)),
            Availability::Ready(ctx) => {
                warn_fallback_once(&format!(
                    "only a software GPU adapter ({}) was found; using the CPU path (use --backend gpu to force it)",
                    ctx.info.name
                ));
                Ok(Engine::Cpu)
            }
            Availability::Unavailable(why) => {
                warn_fallback_once(&format!("{why}; using the CPU path"));
                Ok(Engine::Cpu)
            }
        },
    }
}

/// Whether a render on `backend` runs on the CPU path: `cpu`, and `auto` without a hardware GPU
/// (`gpu` runs on whatever adapter exists, or fails).
pub fn runs_on_cpu(backend: Backend) -> bool {
    matches!(engine(backend), Ok(Engine::Cpu))
}

/// Logs the `auto` backend's fall-back to the CPU path once per process: a fit renders
/// thousands of times, and a warning per render would flood the log (and fill a piped stderr).
fn warn_fallback_once(message: &str) {
    static WARNED: std::sync::Once = std::sync::Once::new();
    WARNED.call_once(|| tracing::warn!("{message}"));
}

/// Renders `mixture` (2D, 1..=4 channels) to a W×H×C image (see the module formula).
pub fn render_mixture(mixture: &Mixture, opts: &RenderOptions) -> Result<Image> {
    render_mixture_report(mixture, opts).map(|(img, _)| img)
}

/// [`render_mixture`] plus what ran and how much work it did.
pub fn render_mixture_report(mixture: &Mixture, opts: &RenderOptions) -> Result<(Image, RenderReport)> {
    let job = Job::new(mixture, opts)?;
    let start = Instant::now();
    let c = mixture.channels();
    let (data, stats, backend, device) = match engine(opts.backend)? {
        Engine::Cpu => {
            let (data, stats) = render_cpu(&job)?;
            (data, stats, "cpu", format!("{:?}", job.simd()))
        }
        Engine::Gpu(ctx) => {
            let (data, stats) = ctx.render(&job)?;
            (data, stats, "gpu", ctx.info.name.clone())
        }
    };
    let image = Image::from_data(opts.width, opts.height, c, data)?;
    let report = RenderReport { backend, device, stats, seconds: start.elapsed().as_secs_f64() };
    tracing::debug!(?report, "render");
    Ok((image, report))
}

fn render_cpu(job: &Job<'_>) -> Result<(Vec<f32>, ForwardStats)> {
    let prepared = job.prepare(&job.frame)?;
    let grid = TileGrid::new(job.frame.width, job.frame.height);
    let c = job.mixture.channels();
    let mut data = vec![0.0f32; job.frame.pixels() * c];
    let stats = cpu::forward(
        job.simd(),
        &prepared.lobes,
        &grid,
        c,
        job.mask_rows(0, job.frame.height),
        job.tuning.max_pairs,
        &mut data,
    );
    Ok((data, stats))
}

/// Back-propagates `dl_dimage = ∂L/∂image` (W×H×C, same shape as the render) to
/// `∂L/∂(w, μ, Σ)` of every lobe (see [`crate::grad`] for the formulas and conventions).
pub fn render_backward(mixture: &Mixture, opts: &RenderOptions, dl_dimage: &Image) -> Result<LobeGrads> {
    if opts.budget.is_some() {
        // A lobe the budget drops would get no gradient, and τ_k depends on the weights.
        return Err(GiloError::InvalidArgument("the backward pass takes a per-lobe tolerance, not a budget".into()));
    }
    let job = Job::new(mixture, opts)?;
    let c = mixture.channels();
    if (dl_dimage.width, dl_dimage.height, dl_dimage.channels) != (opts.width, opts.height, c) {
        return Err(GiloError::Dimension(format!(
            "dL/dimage is {}x{}x{}, the render is {}x{}x{c}",
            dl_dimage.width, dl_dimage.height, dl_dimage.channels, opts.width, opts.height
        )));
    }
    if dl_dimage.data.iter().any(|v| !v.is_finite()) {
        return Err(GiloError::NonFinite("dL/dimage has NaN or infinite values".into()));
    }
    match engine(opts.backend)? {
        Engine::Cpu => {
            let prepared = job.prepare(&job.frame)?;
            let grid = TileGrid::new(job.frame.width, job.frame.height);
            let raw =
                cpu::backward::backward(&prepared.lobes, &grid, c, job.mask_rows(0, job.frame.height), &dl_dimage.data);
            let mut grads = LobeGrads::zeros(mixture.len(), c);
            for (k, r) in raw.iter().enumerate() {
                grads.add_raw(prepared.source[k] as usize, r, mixture, &job.frame, job.filter);
            }
            Ok(grads)
        }
        Engine::Gpu(ctx) => ctx.backward(&job, &dl_dimage.data),
    }
}

/// Direct f64 evaluation of the (filtered, untruncated) mixture at every pixel centre, ignoring
/// any mask: the reference the rasteriser is tested against. O(N·W·H).
pub fn evaluate_direct(mixture: &Mixture, opts: &RenderOptions) -> Result<Image> {
    let frame = opts.frame()?;
    lobe::check_mixture(mixture, None)?;
    let filtered = filtered_mixture(mixture, &frame, opts.filter)?;
    let ev = filtered.evaluator()?;
    let c = mixture.channels();
    let mut data = vec![0.0f32; frame.pixels() * c];
    let mut v = vec![0.0f64; c];
    for j in 0..frame.height {
        for i in 0..frame.width {
            ev.eval_into(&frame.pixel_centre(i, j), &mut v)?;
            let p = (j as usize * frame.width as usize + i as usize) * c;
            for k in 0..c {
                data[p + k] = v[k] as f32;
            }
        }
    }
    Image::from_data(frame.width, frame.height, c, data)
}

/// The mixture with the filter's variance added to every covariance: `Σ_k + diag(F)`.
pub fn filtered_mixture(mixture: &Mixture, frame: &Frame, filter: Filter) -> Result<Mixture> {
    let mut out = Mixture::new(2, mixture.channels())?;
    for l in mixture.lobes() {
        let [a, b, d] = lobe::effective_cov(l.cov, frame, filter);
        out.push(l.weight, l.mean, &[a, b, b, d])?;
    }
    Ok(out)
}
