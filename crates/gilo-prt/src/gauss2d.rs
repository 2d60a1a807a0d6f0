//! The 2D-Gaussian baseline: K Gaussians per vertex over the octahedral square (s, t),
//! `T_v(s, t) ≈ Σ_j w_j N((s, t); μ_j, Σ_j)`, fitted to the texel image of `T_v` with gilo-fit
//! (pixel-filtered splatting, L1 + D-SSIM, Adam). The initialisation is gilo-fit's adaptive one:
//! lobes seeded by importance on the texel values, a compact lobe on an energy outlier.
//!
//! **Relighting** reads the fitted model as the fit saw it: the texel value is
//! `Σ_j w_j N(c_k; μ_j, Σ_j + h²/12 I)` (h = 1/R, gilo-fit's pixel filter), so
//! `B = Σ_k T̂[k] L̄_k / R²`, summed over the texels within 4σ of each lobe.
//!
//! **Collapse.** A fitted lobe is counted as collapsed when its weight (summed over channels,
//! in magnitude) is below 10⁻⁴ of the vertex's total, or its smaller standard deviation is
//! below a quarter texel: it carries nothing, or a spike the texels cannot hold.

use gilo_core::synthetic::Rng;
use gilo_core::{GiloError, Result};
use gilo_fit::fit::{Budget, FitConfig, Fitter};
use gilo_fit::slicer::ImageSlicer;
use gilo_image::Image;
use gilo_raster::options::Backend;
use std::sync::atomic::AtomicBool;

/// One vertex's lobes: per lobe C weights, a mean `(s, t)` and a covariance `(σ_ss, σ_st, σ_tt)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Lobes {
    /// `K·C` weights.
    pub weight: Vec<f64>,
    /// `K·2` means.
    pub mean: Vec<f64>,
    /// `K·3` covariances.
    pub cov: Vec<f64>,
}

/// Fits K lobes to one vertex's transport `values` (R²·C, texel-major) with `iterations` steps;
/// returns the lobes and how many collapsed.
pub fn fit_vertex(
    values: &[f32],
    res: usize,
    channels: usize,
    k: usize,
    iterations: usize,
    seed: u64,
) -> Result<(Lobes, usize)> {
    let zero = values.iter().all(|&v| v == 0.0);
    if zero {
        let lobes = Lobes { weight: vec![0.0; k * channels], mean: vec![0.5; 2 * k], cov: [0.01, 0.0, 0.01].repeat(k) };
        return Ok((lobes, 0));
    }
    let image = Image::from_data(res as u32, res as u32, channels, values.to_vec())?;
    let slicer = ImageSlicer::new(image)?;
    let config = FitConfig {
        budget: Budget::Lobes(k),
        iterations,
        seed: Rng::new(seed).next_u64(),
        densify_every: iterations.max(1),
        checkpoint_every: 0,
        ..FitConfig::default()
    };
    let mut fitter = Fitter::new(&slicer, config, Backend::Cpu)?;
    fitter.run(None, &AtomicBool::new(false), &mut |_| {})?;
    let m = fitter.mixture()?;
    if m.dim() != 2 || m.channels() != channels || m.len() > k {
        return Err(GiloError::Dimension(format!("the fit gave {} lobes of dim {}", m.len(), m.dim())));
    }
    let mut lobes = Lobes { weight: m.weights().to_vec(), mean: m.means().to_vec(), cov: Vec::with_capacity(3 * k) };
    for c in m.covs().chunks_exact(4) {
        lobes.cov.extend([c[0], c[1], c[3]]);
    }
    // Pad to K lobes (a fit may prune some) with empty ones.
    while lobes.mean.len() < 2 * k {
        lobes.weight.extend(std::iter::repeat_n(0.0, channels));
        lobes.mean.extend([0.5, 0.5]);
        lobes.cov.extend([0.01, 0.0, 0.01]);
    }
    let total: f64 = lobes.weight.iter().map(|w| w.abs()).sum();
    let texel = 1.0 / res as f64;
    let collapsed = (0..k)
        .filter(|&j| {
            let w: f64 = lobes.weight[j * channels..(j + 1) * channels].iter().map(|w| w.abs()).sum();
            let [a, b, d] = [lobes.cov[3 * j], lobes.cov[3 * j + 1], lobes.cov[3 * j + 2]];
            let small = (a + d) / 2.0 - (((a - d) / 2.0).powi(2) + b * b).sqrt();
            w < 1e-4 * total || small.max(0.0).sqrt() < 0.25 * texel
        })
        .count();
    Ok((lobes, collapsed))
}

/// `B = Σ_k T̂[k] L̄_k / R²` for one vertex's lobes (module docs); `env` holds the R×R
/// octahedral texel means, RGB. Returns RGB.
pub fn relight_vertex(lobes: &Lobes, channels: usize, env: &[[f64; 3]], res: usize) -> [f64; 3] {
    let h = 1.0 / res as f64;
    let filter = h * h / 12.0;
    let mut out = [0.0; 3];
    for j in 0..lobes.mean.len() / 2 {
        let w = &lobes.weight[j * channels..(j + 1) * channels];
        if w.iter().all(|&x| x == 0.0) {
            continue;
        }
        let (mx, my) = (lobes.mean[2 * j], lobes.mean[2 * j + 1]);
        let (a, b, d) = (lobes.cov[3 * j] + filter, lobes.cov[3 * j + 1], lobes.cov[3 * j + 2] + filter);
        let det = a * d - b * b;
        if det <= 0.0 {
            continue;
        }
        let norm = 1.0 / (2.0 * std::f64::consts::PI * det.sqrt());
        let range = |m: f64, var: f64| {
            let r = 4.0 * var.sqrt();
            let lo = (((m - r) * res as f64).floor().max(0.0)) as usize;
            let hi = (((m + r) * res as f64).ceil().min(res as f64)) as usize;
            lo..hi
        };
        for y in range(my, d) {
            let dy = (y as f64 + 0.5) * h - my;
            for x in range(mx, a) {
                let dx = (x as f64 + 0.5) * h - mx;
                let q = (d * dx * dx - 2.0 * b * dx * dy + a * dy * dy) / det;
                let g = norm * (-0.5 * q).exp() * h * h;
                let l = env[y * res + x];
                for c in 0..3 {
                    out[c] += g * w[if channels == 1 { 0 } else { c }] * l[c];
                }
            }
        }
    }
    out
}
