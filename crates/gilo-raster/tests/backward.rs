//! Backward pass on the CPU path against central finite differences of L = Σ g·I, including
//! lobes cut by the taper edge, the image border, the pixel filter and a patch mask.

mod common;

use common::*;
use gilo_core::Mixture;
use gilo_raster::{
    ANY_BIT, Backend, Cutoff, Filter, Image, MaskImage, PatchMask, RenderOptions, mask_admits, render_backward,
    render_mixture,
};

/// L = Σ g·I with I from the f32 rasteriser.
fn loss(m: &Mixture, o: &RenderOptions, g: &Image) -> f64 {
    dot(g, &render_mixture(m, o).unwrap())
}

/// L = Σ g·I with I the same truncated, filtered, masked function evaluated in f64.
fn loss_f64(m: &Mixture, o: &RenderOptions, g: &Image) -> f64 {
    let frame = o.frame().unwrap();
    let cut = Cutoff::from_tolerance(o.tolerance).unwrap();
    let c = m.channels();
    let mut total = 0.0;
    for (k, l) in m.lobes().enumerate() {
        let [a, b, d] = gilo_raster::lobe::effective_cov(l.cov, &frame, o.filter);
        let det = a * d - b * b;
        let norm = 1.0 / (2.0 * std::f64::consts::PI * det.sqrt());
        for j in 0..o.height {
            for i in 0..o.width {
                let p = j as usize * o.width as usize + i as usize;
                if let Some(mk) = &o.mask
                    && !mask_admits(mk.mask.ids[p], mk.patch_ids[k])
                {
                    continue;
                }
                let [x, y] = frame.pixel_centre(i, j);
                let (dx, dy) = (x - l.mean[0], y - l.mean[1]);
                let q = (d * dx * dx - 2.0 * b * dx * dy + a * dy * dy) / det;
                let v = norm * (-0.5 * q).exp() * cut.taper(q);
                for ch in 0..c {
                    total += g.data[p * c + ch] as f64 * l.weight[ch] * v;
                }
            }
        }
    }
    total
}

/// Adds a step to one parameter (or a symmetric pair) of a mixture.
type Perturb = Box<dyn Fn(&mut Mixture, f64)>;

/// Compares every analytic gradient with a central difference of `loss_f64` (tiny steps, the
/// exact function) or of the f32 render (`f64_ref = false`, coarser steps); `rel` is relative to the largest
/// |gradient| of the same kind (weight, mean, covariance) so tiny entries do not dominate.
fn check_fd(m: &Mixture, o: &RenderOptions, seed: u64, rel: f64, step: f64, f64_ref: bool) {
    let loss = if f64_ref { loss_f64 } else { loss };
    let c = m.channels();
    let mut rng = Rng::new(seed);
    let g = Image::from_data(
        o.width,
        o.height,
        c,
        (0..o.width as usize * o.height as usize * c).map(|_| rng.uniform(-1.0, 1.0) as f32).collect(),
    )
    .unwrap();
    let grads = render_backward(m, o, &g).unwrap();
    let mut worst = [0.0f64; 3];
    let scale = [
        grads.weight.iter().fold(0.0f64, |a, v| a.max(v.abs())),
        grads.mean.iter().fold(0.0f64, |a, v| a.max(v.abs())),
        grads.cov.iter().fold(0.0f64, |a, v| a.max(v.abs())),
    ];
    for i in 0..m.len() {
        let l = m.lobe(i);
        let var = l.cov[0].min(l.cov[3]);
        // (kind, analytic, perturbation)
        let mut cases: Vec<(usize, f64, Perturb, f64)> = Vec::new();
        for k in 0..c {
            cases.push((0, grads.weight[i * c + k], Box::new(move |m, h| m.weights_mut()[i * c + k] += h), 1e-2));
        }
        for d in 0..2 {
            cases.push((
                1,
                grads.mean[i * 2 + d],
                Box::new(move |m, h| m.means_mut()[i * 2 + d] += h),
                step * var.sqrt(),
            ));
        }
        cases.push((2, grads.cov[i * 4], Box::new(move |m, h| m.covs_mut()[i * 4] += h), 0.4 * step * var));
        cases.push((2, grads.cov[i * 4 + 3], Box::new(move |m, h| m.covs_mut()[i * 4 + 3] += h), 0.4 * step * var));
        cases.push((
            2,
            2.0 * grads.cov[i * 4 + 1],
            Box::new(move |m, h| {
                m.covs_mut()[i * 4 + 1] += h;
                m.covs_mut()[i * 4 + 2] += h;
            }),
            0.4 * step * var,
        ));
        for (kind, analytic, perturb, h) in cases {
            let mut plus = m.clone();
            perturb(&mut plus, h);
            let mut minus = m.clone();
            perturb(&mut minus, -h);
            let fd = (loss(&plus, o, &g) - loss(&minus, o, &g)) / (2.0 * h);
            let err = (fd - analytic).abs() / scale[kind].max(1e-30);
            worst[kind] = worst[kind].max(err);
            assert!(err <= rel, "lobe {i} kind {kind}: analytic {analytic} fd {fd} (err {err:.2e})");
        }
    }
    eprintln!(
        "f64 reference: {f64_ref}, step {step}σ: worst relative FD error (w, μ, Σ): {:.2e} {:.2e} {:.2e}",
        worst[0], worst[1], worst[2]
    );
}

fn cpu(w: u32, h: u32, domain: [f64; 4]) -> RenderOptions {
    let mut o = RenderOptions::new(w, h, domain);
    o.backend = Backend::Cpu;
    o
}

#[test]
fn finite_differences_interior() {
    let domain = [0.0, 0.0, 1.0, 1.0];
    let mut m = Mixture::new(2, 3).unwrap();
    m.push(&[1.0, -0.5, 2.0], &[0.4, 0.5], &cov(0.08, 0.04, 0.5)).unwrap();
    m.push(&[0.7, 0.2, -1.0], &[0.6, 0.45], &cov(0.05, 0.09, -0.3)).unwrap();
    m.push(&[0.3, 0.3, 0.3], &[0.5, 0.6], &cov(0.03, 0.03, 0.0)).unwrap();
    let mut o = cpu(96, 80, domain);
    o.tolerance = 1e-6;
    check_fd(&m, &o, 1, 2e-5, 1e-4, true);
    check_fd(&m, &o, 1, 3e-3, 0.05, false);
}

#[test]
fn finite_differences_at_cutoff_edge_and_border() {
    // A large tolerance puts the taper band across many pixels, and the lobes cross the image
    // border: the smooth taper keeps L differentiable, so FD still matches.
    let domain = [0.0, 0.0, 1.0, 1.0];
    let mut m = Mixture::new(2, 1).unwrap();
    m.push(&[1.5], &[0.05, 0.5], &cov(0.1, 0.05, 0.3)).unwrap();
    m.push(&[-0.8], &[0.7, 0.95], &cov(0.06, 0.08, 1.1)).unwrap();
    let mut o = cpu(64, 64, domain);
    o.tolerance = 0.2;
    check_fd(&m, &o, 2, 2e-5, 1e-4, true);
    check_fd(&m, &o, 2, 5e-3, 0.004, false);
}

#[test]
fn finite_differences_pixel_filter_and_mask() {
    let domain = [-1.0, -1.0, 1.0, 1.0];
    let mut m = Mixture::new(2, 2).unwrap();
    m.push(&[1.0, 0.5], &[-0.1, 0.0], &cov(0.05, 0.2, 0.2)).unwrap();
    m.push(&[0.5, -1.0], &[0.15, 0.1], &cov(0.1, 0.06, 0.9)).unwrap();
    m.push(&[0.8, 0.8], &[0.0, -0.2], &cov(0.03, 0.03, 0.0)).unwrap();
    let (w, h) = (48u32, 48u32);
    let mut o = cpu(w, h, domain);
    o.filter = Filter::Pixel;
    o.tolerance = 1e-3;
    // The mask boundary (x = 0) runs through every lobe.
    o.mask = Some(PatchMask {
        mask: MaskImage { width: w, height: h, ids: (0..w * h).map(|p| u32::from(p % w >= w / 2)).collect() },
        patch_ids: vec![0, 1, 1],
    });
    check_fd(&m, &o, 3, 2e-5, 1e-4, true);
    check_fd(&m, &o, 3, 3e-3, 0.05, false);
    // Bit-set ids: the left half admits bits 0b01, the right half 0b11; lobe 1 (bit 0b10) is cut
    // at x = 0, lobes 0 and 2 (bit 0b01) are not.
    let mut bits = o.clone();
    let mk = bits.mask.as_mut().unwrap();
    mk.mask.ids = (0..w * h).map(|p| if p % w >= w / 2 { 3 } else { 1 }).collect();
    mk.patch_ids = vec![ANY_BIT | 1, ANY_BIT | 2, ANY_BIT | 1];
    check_fd(&m, &bits, 4, 2e-5, 1e-4, true);
    // Masked-out lobes get zero gradient.
    let mut o2 = o.clone();
    o2.mask.as_mut().unwrap().patch_ids = vec![5, 5, 5];
    let g = Image::from_data(w, h, 2, vec![1.0; (w * h * 2) as usize]).unwrap();
    let gr = render_backward(&m, &o2, &g).unwrap();
    assert!(gr.weight.iter().chain(&gr.mean).chain(&gr.cov).all(|v| *v == 0.0));
}

#[test]
fn backward_rejects_bad_gradients() {
    let mut m = Mixture::new(2, 1).unwrap();
    m.push(&[1.0], &[0.5, 0.5], &cov(0.1, 0.1, 0.0)).unwrap();
    let o = cpu(8, 8, [0.0, 0.0, 1.0, 1.0]);
    assert!(render_backward(&m, &o, &Image::zeros(8, 7, 1)).is_err());
    let mut nan = Image::zeros(8, 8, 1);
    nan.data[3] = f32::NAN;
    assert!(render_backward(&m, &o, &nan).is_err());
}
