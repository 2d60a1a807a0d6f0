//! The fitting loop: end-to-end gradient against finite differences, convergence on known
//! mixtures (2D, and 3D through conditioning at z), growth to a PSNR target, and bit-exact
//! resume after an interruption.

use gilo_core::synthetic::Rng;
use gilo_core::{Mixture, ops};
use gilo_fit::fit::{Budget, FitConfig, Fitter, Objective, Outcome, SliceChoice};
use gilo_fit::slicer::{ImageSlicer, LobeMask, Slicer, VolumeSlicer};
use gilo_fit::tone::Tone;
use gilo_image::Filter;
use gilo_image::Image;
use gilo_raster::ANY_BIT;
use gilo_raster::render::{Backend, RenderOptions, render_mixture};
use std::sync::atomic::{AtomicBool, Ordering};

fn truth_2d(rng: &mut Rng, n: usize, channels: usize) -> Mixture {
    let mut m = Mixture::new(2, channels).unwrap();
    for _ in 0..n {
        let (sx, sy) = (rng.uniform(0.05, 0.15), rng.uniform(0.05, 0.15));
        let c = rng.uniform(-0.5, 0.5) * sx * sy;
        let w: Vec<f64> = (0..channels).map(|_| rng.uniform(0.02, 0.06)).collect();
        m.push(&w, &[rng.uniform(0.25, 0.75), rng.uniform(0.25, 0.75)], &[sx * sx, c, c, sy * sy]).unwrap();
    }
    m
}

fn render(m: &Mixture, w: u32, h: u32) -> Image {
    let mut o = RenderOptions::new(w, h, [0.0, 0.0, 1.0, 1.0]);
    o.backend = Backend::Cpu;
    o.filter = Filter::Pixel;
    render_mixture(m, &o).unwrap()
}

fn quick(budget: Budget, iterations: usize) -> FitConfig {
    FitConfig { budget, iterations, densify_every: 50, checkpoint_every: 10, ..Default::default() }
}

fn no_stop() -> AtomicBool {
    AtomicBool::new(false)
}

#[test]
fn end_to_end_gradient_matches_finite_differences() {
    let mut rng = Rng::new(1);
    let reference = render(&truth_2d(&mut rng, 4, 2), 40, 28);
    let slicer = ImageSlicer::new(reference).unwrap();
    for (tone, objective) in
        [(Tone::Linear, Objective::L1DSsim), (Tone::Log1p, Objective::L1DSsim), (Tone::Linear, Objective::L2)]
    {
        let cfg = FitConfig { tone, objective, ..quick(Budget::Lobes(5), 10) };
        let fitter = Fitter::new(&slicer, cfg, Backend::Cpu).unwrap();
        let params = fitter.state().params.clone();
        let (_, grad) = fitter.loss_and_grad(&params, 0).unwrap();
        for trial in 0..4 {
            let dir: Vec<f64> = (0..params.data.len()).map(|_| rng.uniform(-1.0, 1.0)).collect();
            let slope: f64 = grad.iter().zip(&dir).map(|(g, d)| g * d).sum();
            let h = 1e-4;
            let at = |s: f64| {
                let mut p = params.clone();
                p.data.iter_mut().zip(&dir).for_each(|(x, d)| *x += s * d);
                fitter.loss_and_grad(&p, 0).unwrap().0
            };
            let numeric = (at(h) - at(-h)) / (2.0 * h);
            let err = (numeric - slope).abs() / numeric.abs().max(1e-12);
            assert!(err < 0.02, "{tone:?} trial {trial}: analytic {slope:e} vs numeric {numeric:e}");
        }
    }
}

/// A lobe mask renders each sliced lobe under its source lobe's id: on the right half, whose
/// pixels lack bit 2, the lobes with z mean below ½ are gone; the left half sees all. The
/// gradient through the mask matches finite differences.
#[test]
fn a_lobe_mask_cuts_lobes_by_their_z_mean_and_keeps_its_gradient() {
    let mut rng = Rng::new(9);
    let (w, h, k) = (32u32, 24u32, 4usize);
    let mut truth = Mixture::new(3, 1).unwrap();
    for i in 0..6 {
        let s = rng.uniform(0.1, 0.2);
        let mean = [rng.uniform(0.3, 0.7), rng.uniform(0.3, 0.7), 0.1 + 0.15 * i as f64];
        truth.push(&[0.05], &mean, &[s * s, 0.0, 0.0, 0.0, s * s, 0.0, 0.0, 0.0, 0.3 * 0.3]).unwrap();
    }
    let slices: Vec<Image> = (0..k)
        .map(|i| render(&ops::condition_on(&truth, &[2], &[(i as f64 + 0.5) / k as f64]).unwrap(), w, h))
        .collect();
    let pixels: Vec<u32> = (0..w * h).map(|p| if p % w < w / 2 { !ANY_BIT } else { !ANY_BIT & !2 }).collect();
    let mask = LobeMask { pixels, axis: 2, intervals: vec![(0.0, 0.5, ANY_BIT | 2)], other: ANY_BIT | 1 };
    let slicer = VolumeSlicer::new(slices, None).unwrap().with_lobe_mask(mask.clone()).unwrap();
    assert!(VolumeSlicer::new(vec![Image::zeros(4, 4, 1)], None).unwrap().with_lobe_mask(mask).is_err());
    let fitter = Fitter::from_mixture(&slicer, quick(Budget::Lobes(6), 10), &truth, Backend::Cpu).unwrap();
    let m = fitter.mixture().unwrap();
    for slice in 0..k {
        let z = (slice as f64 + 0.5) / k as f64;
        let rendered = fitter.render_slice(slice).unwrap();
        let mut high = Mixture::new(3, 1).unwrap();
        for l in m.lobes().filter(|l| l.mean[2] >= 0.5) {
            high.push(l.weight, l.mean, l.cov).unwrap();
        }
        let all = render(&ops::condition_on(&m, &[2], &[z]).unwrap(), w, h);
        let only_high = render(&ops::condition_on(&high, &[2], &[z]).unwrap(), w, h);
        for p in 0..(w * h) as usize {
            let expect = if p % w as usize >= w as usize / 2 { only_high.data[p] } else { all.data[p] };
            assert!((rendered.data[p] - expect).abs() <= 1e-5 * expect.abs().max(1e-3), "slice {slice} pixel {p}");
        }
    }
    let params = fitter.state().params.clone();
    let (_, grad) = fitter.loss_and_grad(&params, 1).unwrap();
    for trial in 0..3 {
        let dir: Vec<f64> = (0..params.data.len()).map(|_| rng.uniform(-1.0, 1.0)).collect();
        let slope: f64 = grad.iter().zip(&dir).map(|(g, d)| g * d).sum();
        let at = |s: f64| {
            let mut p = params.clone();
            p.data.iter_mut().zip(&dir).for_each(|(x, d)| *x += s * d);
            fitter.loss_and_grad(&p, 1).unwrap().0
        };
        let h = 1e-4;
        let numeric = (at(h) - at(-h)) / (2.0 * h);
        let err = (numeric - slope).abs() / numeric.abs().max(1e-12);
        assert!(err < 0.02, "trial {trial}: analytic {slope:e} vs numeric {numeric:e}");
    }
}

#[test]
fn image_fit_converges_on_a_known_mixture() {
    let mut rng = Rng::new(2);
    let reference = render(&truth_2d(&mut rng, 5, 3), 48, 32);
    let slicer = ImageSlicer::new(reference).unwrap();
    let mut fitter = Fitter::new(&slicer, quick(Budget::Lobes(8), 400), Backend::Cpu).unwrap();
    let before = fitter.psnr().unwrap();
    assert_eq!(fitter.run(None, &no_stop(), &mut |_| {}).unwrap(), Outcome::Finished);
    let after = fitter.psnr().unwrap();
    assert!(after > before + 10.0 && after > 35.0, "PSNR {before:.1} → {after:.1} dB");
}

#[test]
fn volume_fit_through_conditioning_at_z() {
    // A 3D mixture's slices at z_k = (k + ½)/K, by the core's conditioning (independent path).
    let mut rng = Rng::new(3);
    let mut truth = Mixture::new(3, 1).unwrap();
    for _ in 0..4 {
        let s = rng.uniform(0.08, 0.14);
        let c = 0.5 * s * 0.15;
        let mean = [rng.uniform(0.3, 0.7), rng.uniform(0.3, 0.7), rng.uniform(0.3, 0.7)];
        truth.push(&[0.05], &mean, &[s * s, 0.0, c, 0.0, s * s, 0.0, c, 0.0, 0.15 * 0.15]).unwrap();
    }
    let k = 6;
    let slices: Vec<Image> = (0..k)
        .map(|i| render(&ops::condition_on(&truth, &[2], &[(i as f64 + 0.5) / k as f64]).unwrap(), 32, 32))
        .collect();
    let slicer = VolumeSlicer::new(slices, None).unwrap();
    assert_eq!((slicer.dim(), slicer.count()), (3, k));
    let mut fitter = Fitter::new(&slicer, quick(Budget::Lobes(10), 600), Backend::Cpu).unwrap();
    let before = fitter.psnr().unwrap();
    fitter.run(None, &no_stop(), &mut |_| {}).unwrap();
    let after = fitter.psnr().unwrap();
    assert!(after > before + 6.0 && after > 28.0, "volume PSNR {before:.1} → {after:.1} dB");
}

#[test]
fn target_psnr_grows_the_model_and_stops() {
    let mut rng = Rng::new(4);
    let reference = render(&truth_2d(&mut rng, 40, 1), 48, 32);
    let slicer = ImageSlicer::new(reference).unwrap();
    let cfg = quick(Budget::TargetPsnr { psnr_db: 42.0, max_lobes: 64 }, 2000);
    let mut fitter = Fitter::new(&slicer, cfg, Backend::Cpu).unwrap();
    fitter.run(None, &no_stop(), &mut |_| {}).unwrap();
    let state = fitter.state();
    let evaluated: Vec<_> = state.history.iter().filter(|h| h.psnr.is_some()).collect();
    assert!(state.iteration < 2000, "stopped at the target, not the cap");
    assert!(evaluated.last().unwrap().psnr.unwrap() >= 42.0);
    assert!(state.params.len() > 16 && state.params.len() <= 64, "grew to {}", state.params.len());
}

#[test]
fn target_rel_l2_grows_the_model_and_stops() {
    let mut rng = Rng::new(6);
    let reference = render(&truth_2d(&mut rng, 40, 1), 48, 32);
    let slicer = ImageSlicer::new(reference).unwrap();
    let cfg = quick(Budget::TargetRelL2 { rel_l2: 0.03, max_lobes: 64 }, 2000);
    let mut fitter = Fitter::new(&slicer, cfg, Backend::Cpu).unwrap();
    fitter.run(None, &no_stop(), &mut |_| {}).unwrap();
    let state = fitter.state();
    let last = state.history.iter().rev().find_map(|h| h.rel_l2).unwrap();
    assert!(state.iteration < 2000, "stopped at the target, not the cap");
    assert!(last <= 0.03 && (fitter.evaluate().unwrap().rel_l2 - last).abs() < 1e-12, "rel L2 {last}");
    assert!(state.params.len() > 16 && state.params.len() <= 64, "grew to {}", state.params.len());
    let bad = FitConfig { budget: Budget::TargetRelL2 { rel_l2: -1.0, max_lobes: 4 }, ..Default::default() };
    assert!(Fitter::new(&slicer, bad, Backend::Cpu).is_err());
}

/// A volume periodic in z: a lobe straddling z = 0 shows in the first and the last slices, and a
/// periodic fit matches both with one lobe set.
#[test]
fn periodic_volume_fit_wraps_z() {
    let mut truth = Mixture::new(3, 1).unwrap();
    truth.push(&[0.04], &[0.4, 0.5, 0.02], &[0.01, 0.0, 0.0, 0.0, 0.01, 0.0, 0.0, 0.0, 0.06 * 0.06]).unwrap();
    truth.push(&[0.03], &[0.6, 0.4, 0.5], &[0.012, 0.002, 0.0, 0.002, 0.008, 0.0, 0.0, 0.0, 0.1 * 0.1]).unwrap();
    let k = 8;
    let slices: Vec<Image> = (0..k)
        .map(|i| {
            let z = (i as f64 + 0.5) / k as f64;
            let mut sum = Mixture::new(2, 1).unwrap();
            for shift in [-1.0, 0.0, 1.0] {
                sum.extend_from(&ops::condition_on(&truth, &[2], &[z + shift]).unwrap()).unwrap();
            }
            render(&sum, 32, 32)
        })
        .collect();
    let last_energy: f32 = slices[k - 1].data.iter().sum();
    assert!(last_energy > 0.1 * slices[0].data.iter().sum::<f32>(), "the lobe wraps into the last slice");
    let slicer = VolumeSlicer::new(slices, None).unwrap().with_periodic_z(true);
    let cfg = FitConfig { batch: 4, ..quick(Budget::Lobes(6), 500) };
    let mut fitter = Fitter::new(&slicer, cfg, Backend::Cpu).unwrap();
    let before = fitter.evaluate().unwrap();
    fitter.run(None, &no_stop(), &mut |_| {}).unwrap();
    let after = fitter.evaluate().unwrap();
    assert!(
        after.rel_l2 < 0.15 && after.rel_l2 < 0.5 * before.rel_l2,
        "rel L2 {:.3} → {:.3}",
        before.rel_l2,
        after.rel_l2
    );
}

#[test]
fn interrupted_fit_resumes_bit_identically() {
    let mut rng = Rng::new(5);
    let reference = render(&truth_2d(&mut rng, 6, 2), 40, 24);
    let slicer = ImageSlicer::new(reference).unwrap();
    // Batches of two slices (of one image) run in parallel; the sum order keeps the bits fixed.
    let cfg = FitConfig { batch: 2, ..quick(Budget::TargetPsnr { psnr_db: 60.0, max_lobes: 40 }, 120) };
    let dir = std::env::temp_dir().join(format!("gilo-fit-resume-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let ckpt = dir.join("fit.checkpoint.json");

    let mut whole = Fitter::new(&slicer, cfg.clone(), Backend::Cpu).unwrap();
    whole.run(None, &no_stop(), &mut |_| {}).unwrap();

    let stop = AtomicBool::new(false);
    let mut first = Fitter::new(&slicer, cfg.clone(), Backend::Cpu).unwrap();
    let outcome = first
        .run(Some(&ckpt), &stop, &mut |p| {
            if p.iteration == 57 {
                stop.store(true, Ordering::SeqCst);
            }
        })
        .unwrap();
    assert_eq!(outcome, Outcome::Interrupted);
    drop(first);
    let mut resumed = Fitter::resume(&slicer, &cfg, &ckpt, Backend::Cpu).unwrap();
    assert_eq!(resumed.state().iteration, 57);
    resumed.run(Some(&ckpt), &no_stop(), &mut |_| {}).unwrap();
    assert_eq!(resumed.state().params, whole.state().params, "same bits as the uninterrupted run");
    assert_eq!(resumed.state().history, whole.state().history);

    let other = FitConfig { seed: 99, ..cfg };
    assert!(Fitter::resume(&slicer, &other, &ckpt, Backend::Cpu).is_err(), "settings must match");
    std::fs::write(&ckpt, "{not json").unwrap();
    let err = Fitter::resume(&slicer, &quick(Budget::Lobes(3), 5), &ckpt, Backend::Cpu).err().unwrap().to_string();
    assert!(err.contains("fit.checkpoint.json"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_configurations_and_inputs_are_rejected() {
    let img = Image::zeros(8, 8, 1);
    let slicer = ImageSlicer::new(img.clone()).unwrap();
    assert!(Fitter::new(&slicer, quick(Budget::Lobes(0), 10), Backend::Cpu).is_err());
    let nan_rate = FitConfig { lr_mean: f64::NAN, ..quick(Budget::Lobes(2), 10) };
    assert!(Fitter::new(&slicer, nan_rate, Backend::Cpu).is_err());
    assert!(VolumeSlicer::new(vec![img.clone(), Image::zeros(4, 8, 1)], None).is_err());
    assert!(VolumeSlicer::new(Vec::new(), None).is_err());
    assert!(ImageSlicer::new(Image::zeros(0, 0, 1)).is_err());
    // An all-black image still fits without NaN.
    let mut f = Fitter::new(&slicer, quick(Budget::Lobes(3), 20), Backend::Cpu).unwrap();
    f.run(None, &no_stop(), &mut |_| {}).unwrap();
    assert!(f.mixture().unwrap().weights().iter().all(|w| w.is_finite()));
}

/// Issue 4's studio failure, in miniature: an HDR map with bright soft boxes (plateaus of 100
/// and 300) and a sun (10⁴) over a dim background. Fitted in the log1p tone, the linear error
/// must stay small: no compact lobe may absorb a plateau and overshoot it.
#[test]
fn hdr_plateaus_are_fitted_without_overshoot() {
    let (w, h) = (64usize, 32usize);
    let mut data = vec![0.0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            let v = &mut data[y * w + x];
            *v = 0.05 + 0.1 * (y as f32 / h as f32);
            if (10..18).contains(&x) && (8..13).contains(&y) {
                *v = 100.0;
            }
            if (40..44).contains(&x) && (20..26).contains(&y) {
                *v = 300.0;
            }
        }
    }
    data[5 * w + 55] = 1e4;
    let reference = Image::from_data(w as u32, h as u32, 1, data).unwrap();
    let slicer = ImageSlicer::new(reference.clone()).unwrap();
    let cfg = FitConfig { tone: Tone::Log1p, ..quick(Budget::Lobes(30), 800) };
    let mut fitter = Fitter::new(&slicer, cfg, Backend::Cpu).unwrap();
    fitter.run(None, &no_stop(), &mut |_| {}).unwrap();
    let fitted = fitter.render_slice(0).unwrap();
    let rel = gilo_image::metrics::rel_l2(&fitted, &reference, None).unwrap();
    let peak_box =
        (10..18).flat_map(|x| (8..13).map(move |y| (x, y))).map(|(x, y)| fitted.data[y * w + x]).fold(0.0f32, f32::max);
    eprintln!("linear rel L2 {rel:.4}, plateau peak {peak_box:.1}");
    assert!(rel < 0.3, "linear rel L2 {rel}");
    assert!(peak_box < 200.0, "the 100-plateau reads up to {peak_box}");
}

/// On sparse Monte Carlo counts (most pixels 0, a few large: a histogram with few samples per
/// bin), L1 fits the median and loses mass, while L2 fits the mean: the reason a Poisson
/// kernel fitted to walk counts may use `Objective::L2`.
#[test]
fn l2_keeps_the_mass_of_sparse_counts_where_l1_loses_it() {
    let mut truth = Mixture::new(2, 1).unwrap();
    truth.push(&[1.0], &[0.5, 0.5], &[0.04, 0.0, 0.0, 0.04]).unwrap();
    let clean = render(&truth, 48, 48);
    // Each pixel: n ~ Poisson(λ) counts with λ = value/peak, scaled back so E = value.
    let peak = clean.data.iter().fold(0.0f32, |a, &v| a.max(v)) as f64;
    let mut rng = Rng::new(5);
    let noisy: Vec<f32> = clean
        .data
        .iter()
        .map(|&v| {
            let lambda = v as f64 / peak;
            let (mut n, mut p, limit) = (0u32, 1.0, (-lambda).exp());
            loop {
                p *= rng.uniform(0.0, 1.0);
                if p <= limit {
                    break;
                }
                n += 1;
            }
            (n as f64 * peak) as f32
        })
        .collect();
    let slicer = ImageSlicer::new(Image::from_data(48, 48, 1, noisy).unwrap()).unwrap();
    let mass = |objective: Objective| {
        let cfg = FitConfig { objective, ..quick(Budget::Lobes(8), 800) };
        let mut fitter = Fitter::new(&slicer, cfg, Backend::Cpu).unwrap();
        fitter.run(None, &no_stop(), &mut |_| {}).unwrap();
        fitter.mixture().unwrap().weights().iter().sum::<f64>()
    };
    let (l1, l2) = (mass(Objective::L1DSsim), mass(Objective::L2));
    println!("fitted mass: L1 + D-SSIM {l1:.3}, L2 {l2:.3} (truth 1)");
    assert!((l2 - 1.0).abs() < 0.1, "L2 mass {l2}");
    assert!(l1 < 0.7, "L1 mass {l1}");
}

/// A slicer seen through a wrapper that declares two kinds (even and odd slices) and, when
/// `lazy`, asks the fitter to make each slice when drawn.
struct TwoKinds<'a> {
    inner: &'a VolumeSlicer,
    lazy: bool,
    made: std::sync::atomic::AtomicUsize,
}

impl Slicer for TwoKinds<'_> {
    fn dim(&self) -> usize {
        self.inner.dim()
    }
    fn channels(&self) -> usize {
        self.inner.channels()
    }
    fn count(&self) -> usize {
        self.inner.count()
    }
    fn slice(&self, index: usize) -> gilo_core::Result<gilo_fit::slicer::Slice> {
        self.made.fetch_add(1, Ordering::SeqCst);
        self.inner.slice(index)
    }
    fn bounds(&self) -> Vec<[f64; 2]> {
        self.inner.bounds()
    }
    fn kinds(&self) -> usize {
        2
    }
    fn kind(&self, index: usize) -> usize {
        index % 2
    }
    fn keep_prepared(&self) -> bool {
        !self.lazy
    }
}

#[test]
fn lazy_slices_alternate_kinds_and_growth_to_a_count() {
    let mut rng = Rng::new(8);
    let truth = truth_2d(&mut rng, 12, 1);
    let slices: Vec<Image> = (0..6).map(|_| render(&truth, 24, 24)).collect();
    let volume = VolumeSlicer::new(slices, None).unwrap();
    let cfg = FitConfig { slice_choice: SliceChoice::AlternateKinds, ..quick(Budget::GrowTo(40), 300) };
    let run = |lazy: bool| {
        let slicer = TwoKinds { inner: &volume, lazy, made: 0.into() };
        let mut fitter = Fitter::new(&slicer, cfg.clone(), Backend::Cpu).unwrap();
        assert_eq!(fitter.state().params.len(), 16, "GrowTo starts from a few lobes");
        fitter.run(None, &no_stop(), &mut |_| {}).unwrap();
        (fitter.mixture().unwrap(), slicer.made.load(Ordering::SeqCst), fitter.state().history.clone())
    };
    let (kept, made_kept, history) = run(false);
    let (lazy, made_lazy, _) = run(true);
    assert_eq!(kept, lazy, "lazy slices give the same bits as prepared ones");
    assert!(made_lazy > 10 * made_kept, "lazy slices are made when drawn ({made_lazy} vs {made_kept})");
    assert_eq!(kept.len(), 40, "grown to the count and held");
    let grown: Vec<usize> = history.iter().map(|h| h.lobes).collect();
    assert!(grown.windows(2).all(|w| w[1] >= w[0]) && grown[0] < 40, "grew monotonically: {grown:?}");
    let cap = FitConfig { budget: Budget::GrowTo(0), ..cfg };
    assert!(Fitter::new(&volume, cap, Backend::Cpu).is_err());
}

/// A lobe that steps past its span's end comes back by the span's period (its slices see it
/// through its images at `z ± (hi − lo)`), so it stays in its span. Before, a span took each lobe
/// by its z modulo 1: a lobe of the last span stepping past 1 joined the first span, and its own
/// span's slices lost it (on the open curve, a slit's lobes by a tip at z = 1 went missing).
/// Here the truth is span b's lobe at z = 0.62, which b's slices by its end see at 1.02; the fit
/// starts from one lobe at 0.97, which the slices pull up past 1.
#[test]
fn a_lobe_stepping_past_its_spans_end_stays_in_its_span() {
    use gilo_fit::slice::ZSpan;
    let spans = vec![ZSpan { lo: 0.0, hi: 0.6, closed: true }, ZSpan { lo: 0.6, hi: 1.0, closed: true }];
    let cov = [0.02, 0.0, 0.0, 0.0, 0.02, 0.0, 0.0, 0.0, 0.03 * 0.03];
    let mut truth = Mixture::new(3, 1).unwrap();
    truth.push(&[0.05], &[0.5, 0.5, 0.62], &cov).unwrap();
    let k = 40;
    let slices: Vec<Image> = (0..k)
        .map(|i| {
            let z = (i as f64 + 0.5) / k as f64;
            let mut sum = Mixture::new(2, 1).unwrap();
            if z >= 0.6 {
                for shift in [-0.4, 0.0, 0.4] {
                    sum.extend_from(&ops::condition_on(&truth, &[2], &[z + shift]).unwrap()).unwrap();
                }
            }
            render(&sum, 16, 16)
        })
        .collect();
    let slicer = VolumeSlicer::new(slices, None).unwrap().with_z_spans(spans).unwrap();
    let mut start = Mixture::new(3, 1).unwrap();
    start.push(&[0.05], &[0.5, 0.5, 0.97], &cov).unwrap();
    let cfg = FitConfig { batch: 8, ..quick(Budget::Lobes(1), 300) };
    let mut fitter = Fitter::from_mixture(&slicer, cfg, &start, Backend::Cpu).unwrap();
    fitter.run(None, &no_stop(), &mut |_| {}).unwrap();
    let fitted = fitter.mixture().unwrap();
    let after = fitter.evaluate().unwrap();
    let z = fitted.lobe(0).mean[2];
    println!("z 0.97 → {z:.4}, rel L2 {:.3}", after.rel_l2);
    assert_eq!(fitted.len(), 1);
    assert!((0.6..1.0).contains(&z) && (z - 0.62).abs() < 0.02, "the lobe left its span or missed the truth: z = {z}");
    assert!(after.rel_l2 < 0.1, "rel L2 {}", after.rel_l2);
}
