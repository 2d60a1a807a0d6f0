//! Image quality figures and the equal-float baseline that a fit must beat.
//!
//! - `psnr_log1p`: PSNR of `ln(1 + max(x, 0))` with the reference's peak, the HDR-friendly figure.
//! - relative L2 (`gilo_image::metrics::rel_l2`): `‖x − y‖₂ / ‖y‖₂` of linear radiance.
//! - [`equal_float_baseline`]: the image box-downsampled to the largest grid with the same aspect
//!   that stores at most the given number of floats, then bilinearly upsampled back (pixel-centre
//!   aligned, clamped at the borders).

use gilo_core::{GiloError, Result};
use gilo_image::{Image, metrics};

/// PSNR (dB) of `ln(1 + max(x, 0))` between `x` and the reference `y`, peak = max of the reference.
pub fn psnr_log1p(x: &Image, y: &Image) -> Result<f64> {
    let t = |im: &Image| Image { data: im.data.iter().map(|&v| v.max(0.0).ln_1p()).collect(), ..im.clone() };
    let (tx, ty) = (t(x), t(y));
    let peak = ty.data.iter().fold(0.0f32, |p, &v| p.max(v));
    metrics::psnr(&tx, &ty, f64::from(peak), None)
}

/// Floats stored by a 2D mixture of `lobes` lobes with C channels: C weights + 2 mean + 3 cov.
pub fn mixture_floats(lobes: usize, channels: usize) -> usize {
    lobes * (channels + 5)
}

/// The equal-float baseline of `image` for a budget of `floats` values, and its grid size.
pub fn equal_float_baseline(image: &Image, floats: usize) -> Result<(Image, (u32, u32))> {
    let (w, h, c) = (image.width as usize, image.height as usize, image.channels);
    let aspect = w as f64 / h as f64;
    let mut gh = ((floats as f64 / (c as f64 * aspect)).sqrt().floor() as usize).clamp(1, h);
    let mut gw = ((gh as f64 * aspect).floor() as usize).clamp(1, w);
    while gw * gh * c > floats && gh > 1 {
        gh -= 1;
        gw = ((gh as f64 * aspect).floor() as usize).clamp(1, w);
    }
    // Box-downsample: each coarse cell averages the fine pixels whose centres fall inside it.
    let mut small = vec![0.0f64; gw * gh * c];
    let mut count = vec![0usize; gw * gh];
    for y in 0..h {
        let cy = (y * gh) / h;
        for x in 0..w {
            let cx = (x * gw) / w;
            count[cy * gw + cx] += 1;
            for k in 0..c {
                small[(cy * gw + cx) * c + k] += image.data[(y * w + x) * c + k] as f64;
            }
        }
    }
    for (i, n) in count.iter().enumerate() {
        for k in 0..c {
            small[i * c + k] /= (*n).max(1) as f64;
        }
    }
    // Bilinear upsample with pixel-centre alignment.
    let mut out = vec![0.0f32; w * h * c];
    let coord = |p: usize, fine: usize, coarse: usize| -> (usize, usize, f64) {
        let u = ((p as f64 + 0.5) * coarse as f64 / fine as f64 - 0.5).clamp(0.0, (coarse - 1) as f64);
        let i0 = u.floor() as usize;
        (i0, (i0 + 1).min(coarse - 1), u - i0 as f64)
    };
    for y in 0..h {
        let (y0, y1, fy) = coord(y, h, gh);
        for x in 0..w {
            let (x0, x1, fx) = coord(x, w, gw);
            for k in 0..c {
                let s = |xx: usize, yy: usize| small[(yy * gw + xx) * c + k];
                let v = (1.0 - fy) * ((1.0 - fx) * s(x0, y0) + fx * s(x1, y0))
                    + fy * ((1.0 - fx) * s(x0, y1) + fx * s(x1, y1));
                out[(y * w + x) * c + k] = v as f32;
            }
        }
    }
    Ok((Image::from_data(image.width, image.height, c, out)?, (gw as u32, gh as u32)))
}

/// Box-downsamples `image` by an integer factor (used to bring environment maps to fit size).
pub fn box_downsample(image: &Image, width: u32, height: u32) -> Result<Image> {
    let (w, h, c) = (image.width as usize, image.height as usize, image.channels);
    let (nw, nh) = (width as usize, height as usize);
    if nw == 0 || nh == 0 || !w.is_multiple_of(nw) || !h.is_multiple_of(nh) {
        return Err(GiloError::InvalidArgument(format!("cannot box-downsample {w}x{h} to {nw}x{nh}")));
    }
    let (fx, fy) = (w / nw, h / nh);
    let mut out = vec![0.0f32; nw * nh * c];
    for y in 0..nh {
        for x in 0..nw {
            for k in 0..c {
                let mut s = 0.0f64;
                for dy in 0..fy {
                    for dx in 0..fx {
                        s += image.data[((y * fy + dy) * w + x * fx + dx) * c + k] as f64;
                    }
                }
                out[(y * nw + x) * c + k] = (s / (fx * fy) as f64) as f32;
            }
        }
    }
    Image::from_data(width, height, c, out)
}

/// A fit against the equal-float baseline on one image.
#[derive(Debug, Clone, serde::Serialize)]
pub struct QualityRow {
    /// Lobes in the fit.
    pub lobes: usize,
    /// Floats the fit stores (and the baseline may use).
    pub floats: usize,
    /// PSNR (dB) of ln(1 + x), fit.
    pub fit_psnr_log1p: f64,
    /// Relative L2 of linear radiance, fit.
    pub fit_rel_l2: f64,
    /// Baseline grid.
    pub baseline_grid: (u32, u32),
    /// PSNR (dB) of ln(1 + x), baseline.
    pub baseline_psnr_log1p: f64,
    /// Relative L2 of linear radiance, baseline.
    pub baseline_rel_l2: f64,
    /// Fit time, seconds.
    pub seconds: f64,
    /// The brightest reference pixel's distance (pixels) to the nearest lobe mean whose
    /// standard deviation is at most 3 pixels, if any: the sun survives as a compact lobe.
    pub sun_lobe_distance_px: Option<f64>,
    /// Whether the map has a sun at all: at most [`SUN_MAX_PIXELS`] pixels above half the peak.
    pub has_sun: bool,
}

/// A map "has a sun" when at most this many pixels exceed half its peak (summed channels).
pub const SUN_MAX_PIXELS: usize = 16;

/// Whether `image` has a compact peak (a sun): see [`SUN_MAX_PIXELS`].
pub fn has_sun(image: &Image) -> bool {
    let sums: Vec<f32> = image.data.chunks_exact(image.channels).map(|px| px.iter().sum()).collect();
    let peak = sums.iter().fold(0.0f32, |a, b| a.max(*b));
    peak > 0.0 && sums.iter().filter(|v| **v > 0.5 * peak).count() <= SUN_MAX_PIXELS
}

/// Distance (pixels) from the brightest pixel of `image` (domain `[0,1]²`) to the nearest lobe of
/// `m` whose largest axis standard deviation is at most `max_sigma_px` pixels.
pub fn compact_lobe_near_peak(image: &Image, m: &gilo_core::Mixture, max_sigma_px: f64) -> Option<f64> {
    let c = image.channels;
    let (p, _) = image
        .data
        .chunks_exact(c)
        .map(|px| px.iter().sum::<f32>())
        .enumerate()
        .fold((0, f32::NEG_INFINITY), |best, (i, v)| if v > best.1 { (i, v) } else { best });
    let (w, h) = (image.width as f64, image.height as f64);
    let (px, py) = ((p % image.width as usize) as f64 + 0.5, (p / image.width as usize) as f64 + 0.5);
    m.lobes()
        .filter(|l| {
            (l.cov[0] * w * w).sqrt().max((l.cov[3] * h * h).sqrt()) <= max_sigma_px
                && l.weight.iter().any(|x| *x > 0.0)
        })
        .map(|l| ((l.mean[0] * w - px).powi(2) + (l.mean[1] * h - py).powi(2)).sqrt())
        .min_by(f64::total_cmp)
}

/// Fits `lobes` lobes to `image` with `config` (budget overridden) and measures it against the
/// equal-float baseline.
pub fn compare_with_baseline(
    image: &Image,
    lobes: usize,
    config: &crate::fit::FitConfig,
    backend: gilo_raster::render::Backend,
) -> Result<QualityRow> {
    let slicer = crate::slicer::ImageSlicer::new(image.clone())?;
    let cfg = crate::fit::FitConfig { budget: crate::fit::Budget::Lobes(lobes), ..config.clone() };
    let start = std::time::Instant::now();
    let mut fitter = crate::fit::Fitter::new(&slicer, cfg, backend)?;
    fitter.run(None, &std::sync::atomic::AtomicBool::new(false), &mut |_| {})?;
    let seconds = start.elapsed().as_secs_f64();
    let fitted = fitter.render_slice(0)?;
    let m = fitter.mixture()?;
    let floats = mixture_floats(m.len(), image.channels);
    let (base, grid) = equal_float_baseline(image, floats)?;
    Ok(QualityRow {
        lobes: m.len(),
        floats,
        fit_psnr_log1p: psnr_log1p(&fitted, image)?,
        fit_rel_l2: metrics::rel_l2(&fitted, image, None)?,
        baseline_grid: grid,
        baseline_psnr_log1p: psnr_log1p(&base, image)?,
        baseline_rel_l2: metrics::rel_l2(&base, image, None)?,
        seconds,
        sun_lobe_distance_px: compact_lobe_near_peak(image, &m, 3.0),
        has_sun: has_sun(image),
    })
}
