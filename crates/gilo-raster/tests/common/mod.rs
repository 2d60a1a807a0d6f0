//! Shared test helpers: deterministic random mixtures, references and GPU gating.
#![allow(dead_code)]

use gilo_core::Mixture;
use gilo_raster::gpu::{self, Availability};
use gilo_raster::{Image, RenderOptions};

pub use gilo_core::synthetic::Rng;

/// Covariance with standard deviations (s1, s2) rotated by `angle`, row-major.
pub fn cov(s1: f64, s2: f64, angle: f64) -> [f64; 4] {
    let (c, s) = (angle.cos(), angle.sin());
    let (a, b) = (s1 * s1, s2 * s2);
    let xx = c * c * a + s * s * b;
    let yy = s * s * a + c * c * b;
    let xy = c * s * (a - b);
    [xx, xy, xy, yy]
}

/// `n` random lobes over `domain` with world σ in `[smin, smax]`, weights in [-0.5, 1.5] (C ch).
pub fn random_mixture(seed: u64, n: usize, channels: usize, domain: [f64; 4], smin: f64, smax: f64) -> Mixture {
    let mut rng = Rng::new(seed);
    let mut m = Mixture::new(2, channels).unwrap();
    for _ in 0..n {
        let w: Vec<f64> = (0..channels).map(|_| rng.uniform(-0.5, 1.5)).collect();
        let mean = [rng.uniform(domain[0], domain[2]), rng.uniform(domain[1], domain[3])];
        let c = cov(rng.uniform(smin, smax), rng.uniform(smin, smax), rng.uniform(0.0, std::f64::consts::PI));
        m.push(&w, &mean, &c).unwrap();
    }
    m
}

/// The GPU context, or `None` with a printed skip message; panics when GILO_REQUIRE_GPU=1.
pub fn gpu_or_skip(test: &str) -> bool {
    match gpu::context() {
        Availability::Ready(ctx) => {
            eprintln!("{test}: GPU adapter {} ({:?})", ctx.info.name, ctx.info.device_type);
            true
        }
        Availability::Unavailable(why) => {
            if gpu::gpu_required() {
                panic!("{test}: GILO_REQUIRE_GPU=1 but no GPU: {why}");
            }
            eprintln!("skipping {test}: no GPU ({why}); set GILO_REQUIRE_GPU=1 to fail instead");
            false
        }
    }
}

/// Pointwise truncation bound in f64 at every pixel: `Σ_k |w_kc| N_k(p) [q_k(p) > q_in]`,
/// plus `|w_kc| N_k(p)` (for the relative f32/exp error budget), per channel.
pub fn truncation_bound(m: &Mixture, opts: &RenderOptions) -> (Image, Image) {
    let frame = opts.frame().unwrap();
    let cut = gilo_raster::Cutoff::from_tolerance(opts.tolerance).unwrap();
    let c = m.channels();
    let mut trunc = Image::zeros(opts.width, opts.height, c);
    let mut absv = Image::zeros(opts.width, opts.height, c);
    for l in m.lobes() {
        let [a, b, d] = gilo_raster::lobe::effective_cov(l.cov, &frame, opts.filter);
        let det = a * d - b * b;
        let norm = 1.0 / (2.0 * std::f64::consts::PI * det.sqrt());
        for j in 0..opts.height {
            for i in 0..opts.width {
                let [x, y] = frame.pixel_centre(i, j);
                let (dx, dy) = (x - l.mean[0], y - l.mean[1]);
                let q = (d * dx * dx - 2.0 * b * dx * dy + a * dy * dy) / det;
                let v = norm * (-0.5 * q).exp();
                let p = (j as usize * opts.width as usize + i as usize) * c;
                for k in 0..c {
                    let wv = (l.weight[k] * v).abs() as f32;
                    absv.data[p + k] += wv;
                    if q > cut.q_in {
                        trunc.data[p + k] += wv;
                    }
                }
            }
        }
    }
    (trunc, absv)
}

/// Asserts |render − direct| ≤ trunc + 2e-5·Σ|w|N + 1e-30 at every sample; returns the worst
/// ratio of the error to that bound.
pub fn assert_within_bound(render: &Image, direct: &Image, trunc: &Image, absv: &Image) -> f64 {
    let mut worst: f64 = 0.0;
    for i in 0..render.data.len() {
        let err = (render.data[i] as f64 - direct.data[i] as f64).abs();
        let bound = trunc.data[i] as f64 + 2e-5 * absv.data[i] as f64 + 1e-30;
        assert!(
            err <= bound,
            "sample {i}: render {} direct {} err {err} bound {bound}",
            render.data[i],
            direct.data[i]
        );
        worst = worst.max(err / bound);
    }
    worst
}

/// L = Σ g·I in f64.
pub fn dot(g: &Image, img: &Image) -> f64 {
    g.data.iter().zip(&img.data).map(|(a, b)| *a as f64 * *b as f64).sum()
}
