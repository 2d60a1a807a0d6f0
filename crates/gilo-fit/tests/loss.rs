//! Loss tests: central finite differences in f64 for every loss, with and without a mask; zero
//! loss and gradient for equal images; SSIM(x, x) = 1; the analytic SSIM of constant images.

use gilo_core::synthetic::Rng;
use gilo_fit::loss::{self, ImageShape, LossKind, Mask, SsimParams};
use std::time::Instant;

const SHAPE: ImageShape = ImageShape { width: 17, height: 13, channels: 2 };

fn random_image(rng: &mut Rng, shape: ImageShape) -> Vec<f64> {
    (0..shape.values()).map(|_| rng.uniform(0.0, 1.0)).collect()
}

/// A mask with zeros, fractional weights and ones.
fn random_mask(rng: &mut Rng, shape: ImageShape) -> Vec<f32> {
    (0..shape.pixels())
        .map(|_| {
            let u = rng.uniform(0.0, 1.0);
            if u < 0.3 {
                0.0
            } else if u < 0.5 {
                u as f32
            } else {
                1.0
            }
        })
        .collect()
}

fn kinds() -> Vec<(&'static str, LossKind)> {
    vec![
        ("l1", LossKind::L1),
        ("l2", LossKind::L2),
        ("dssim", LossKind::DSsim(SsimParams::default())),
        ("l1_dssim", LossKind::default()),
        ("dssim_range_2", LossKind::DSsim(SsimParams { data_range: 2.0, ..SsimParams::default() })),
    ]
}

/// Checks every gradient entry against `(L(x + h e) − L(x − h e)) / 2h`.
fn check_fd(kind: &LossKind, mask: Option<&[f32]>, seed: u64) {
    let mut rng = Rng::new(seed);
    let pred = random_image(&mut rng, SHAPE);
    let target = random_image(&mut rng, SHAPE);
    let m = mask.map(Mask::F32);
    let out = loss::loss(kind, SHAPE, &pred, &target, m).unwrap();
    assert!(out.value.is_finite() && out.value > 0.0);
    let h = 1e-6;
    let mut worst: f64 = 0.0;
    let scale = out.grad.iter().fold(0.0f64, |a, g| a.max(g.abs()));
    for i in 0..pred.len() {
        let mut p = pred.clone();
        p[i] += h;
        let up = loss::loss(kind, SHAPE, &p, &target, m).unwrap().value;
        p[i] -= 2.0 * h;
        let down = loss::loss(kind, SHAPE, &p, &target, m).unwrap().value;
        let fd = (up - down) / (2.0 * h);
        worst = worst.max((fd - out.grad[i]).abs());
        if let Some(mask) = mask
            && mask[i / SHAPE.channels] == 0.0
        {
            assert_eq!(out.grad[i], 0.0, "masked-out pixel must get zero gradient");
        }
    }
    assert!(worst <= 1e-7 * scale.max(1e-3) + 1e-10, "{kind:?}: worst FD error {worst} vs gradient scale {scale}");
}

#[test]
fn finite_differences_without_mask() {
    for (i, (_, kind)) in kinds().iter().enumerate() {
        check_fd(kind, None, 11 + i as u64);
    }
}

#[test]
fn finite_differences_with_mask() {
    let mask = random_mask(&mut Rng::new(99), SHAPE);
    for (i, (_, kind)) in kinds().iter().enumerate() {
        check_fd(kind, Some(&mask), 31 + i as u64);
    }
}

#[test]
fn masked_out_pixels_do_not_change_the_loss() {
    let mut rng = Rng::new(5);
    let pred = random_image(&mut rng, SHAPE);
    let target = random_image(&mut rng, SHAPE);
    let mask = random_mask(&mut rng, SHAPE);
    let zero = mask.iter().position(|m| *m == 0.0).unwrap();
    for (_, kind) in kinds() {
        let a = loss::loss(&kind, SHAPE, &pred, &target, Some(Mask::F32(&mask))).unwrap().value;
        let mut p = pred.clone();
        let mut t = target.clone();
        p[zero * SHAPE.channels] += 0.7;
        t[zero * SHAPE.channels + 1] -= 0.4;
        let b = loss::loss(&kind, SHAPE, &p, &t, Some(Mask::F32(&mask))).unwrap().value;
        assert_eq!(a, b, "{kind:?}");
    }
}

#[test]
fn u8_mask_matches_binary_f32_mask() {
    let mut rng = Rng::new(6);
    let pred = random_image(&mut rng, SHAPE);
    let target = random_image(&mut rng, SHAPE);
    let m8: Vec<u8> = (0..SHAPE.pixels()).map(|_| if rng.uniform(0.0, 1.0) < 0.4 { 0 } else { 255 }).collect();
    let m32: Vec<f32> = m8.iter().map(|&v| if v == 0 { 0.0 } else { 1.0 }).collect();
    for (_, kind) in kinds() {
        let a = loss::loss(&kind, SHAPE, &pred, &target, Some(Mask::U8(&m8))).unwrap();
        let b = loss::loss(&kind, SHAPE, &pred, &target, Some(Mask::F32(&m32))).unwrap();
        assert_eq!(a, b);
    }
}

#[test]
fn identical_images_give_zero_loss_and_gradient() {
    let img = random_image(&mut Rng::new(7), SHAPE);
    let mask = random_mask(&mut Rng::new(8), SHAPE);
    for (_, kind) in kinds() {
        for m in [None, Some(Mask::F32(&mask))] {
            let out = loss::loss(&kind, SHAPE, &img, &img, m).unwrap();
            assert!(out.value.abs() < 1e-15, "{kind:?}: {}", out.value);
            assert!(out.grad.iter().all(|g| g.abs() < 1e-13), "{kind:?}");
        }
    }
}

#[test]
fn ssim_of_an_image_with_itself_is_one() {
    let img = random_image(&mut Rng::new(9), SHAPE);
    let s = loss::ssim(SsimParams::default(), SHAPE, &img, &img, None).unwrap();
    assert!((s - 1.0).abs() < 1e-14, "{s}");
}

#[test]
fn ssim_of_constant_images_matches_the_analytic_value() {
    // σ = 0 everywhere, so S = (2ab + C1) / (a² + b² + C1) at every pixel, borders included
    // (the renormalised window averages a constant exactly).
    let (a, b) = (0.3, 0.7);
    let shape = ImageShape { width: 9, height: 6, channels: 1 };
    let params = SsimParams::default();
    let c1 = (0.01f64).powi(2);
    let expected = (2.0 * a * b + c1) / (a * a + b * b + c1);
    let s = loss::ssim(params, shape, &vec![a; 54], &vec![b; 54], None).unwrap();
    assert!((s - expected).abs() < 1e-12, "{s} vs {expected}");
    let d = loss::dssim(params, shape, &vec![a; 54], &vec![b; 54], None).unwrap().value;
    assert!((d - 0.5 * (1.0 - expected)).abs() < 1e-12);
}

#[test]
fn pointwise_losses_match_their_definitions() {
    let shape = ImageShape { width: 2, height: 1, channels: 2 };
    let pred = [1.0, 0.0, 0.5, 0.25];
    let target = [0.0, 0.0, 0.0, 0.75];
    let l1 = loss::l1(shape, &pred, &target, None).unwrap();
    assert!((l1.value - (1.0 + 0.0 + 0.5 + 0.5) / 4.0).abs() < 1e-15);
    assert_eq!(l1.grad, vec![0.25, 0.0, 0.25, -0.25]);
    let l2 = loss::l2(shape, &pred, &target, Some(Mask::F32(&[1.0, 0.0]))).unwrap();
    assert!((l2.value - 0.5).abs() < 1e-15);
    assert_eq!(l2.grad, vec![1.0, 0.0, 0.0, 0.0]);
}

#[test]
fn f32_images_agree_with_f64() {
    let mut rng = Rng::new(12);
    let pred = random_image(&mut rng, SHAPE);
    let target = random_image(&mut rng, SHAPE);
    let p32: Vec<f32> = pred.iter().map(|&v| v as f32).collect();
    let t32: Vec<f32> = target.iter().map(|&v| v as f32).collect();
    let p64: Vec<f64> = p32.iter().map(|&v| f64::from(v)).collect();
    let t64: Vec<f64> = t32.iter().map(|&v| f64::from(v)).collect();
    let a = loss::loss(&LossKind::default(), SHAPE, &p32, &t32, None).unwrap();
    let b = loss::loss(&LossKind::default(), SHAPE, &p64, &t64, None).unwrap();
    assert_eq!(a.value, b.value);
    for (g32, g64) in a.grad.iter().zip(&b.grad) {
        assert_eq!(*g32, *g64 as f32);
    }
}

#[test]
fn bad_inputs_are_errors_and_empty_masks_are_zero() {
    let img = vec![0.5f64; SHAPE.values()];
    let kind = LossKind::default();
    assert!(loss::loss(&kind, SHAPE, &img[1..], &img, None).is_err());
    assert!(loss::loss(&kind, SHAPE, &img, &img, Some(Mask::F32(&[1.0; 3]))).is_err());
    assert!(loss::loss(&kind, SHAPE, &img, &img, Some(Mask::F32(&vec![-1.0; SHAPE.pixels()]))).is_err());
    let mut nan = img.clone();
    nan[3] = f64::NAN;
    assert!(loss::loss(&kind, SHAPE, &nan, &img, None).is_err());
    let bad = LossKind::DSsim(SsimParams { data_range: 0.0, ..SsimParams::default() });
    assert!(loss::loss(&bad, SHAPE, &img, &img, None).is_err());
    assert!(
        loss::loss(&LossKind::L1DSsim { lambda: f64::NAN, ssim: SsimParams::default() }, SHAPE, &img, &img, None)
            .is_err()
    );
    let empty = ImageShape { width: 0, height: 3, channels: 1 };
    assert!(loss::loss::<f64>(&kind, empty, &[], &[], None).is_err());
    let out = loss::loss(&kind, SHAPE, &img, &vec![0.1; img.len()], Some(Mask::U8(&vec![0; SHAPE.pixels()]))).unwrap();
    assert_eq!(out.value, 0.0);
    assert!(out.grad.iter().all(|g| *g == 0.0));
}

#[test]
fn tiny_images_smaller_than_the_window() {
    let shape = ImageShape { width: 1, height: 3, channels: 1 };
    let out = loss::loss(&LossKind::default(), shape, &[0.1f64, 0.5, 0.9], &[0.2, 0.4, 0.3], None).unwrap();
    assert!(out.value.is_finite() && out.grad.iter().all(|g| g.is_finite()));
}

/// Timing of the default loss and gradient on a 256×128×3 f32 image (printed; the bound is
/// loose because the test machine is shared).
#[test]
fn loss_and_gradient_256x128x3_is_fast() {
    let shape = ImageShape { width: 256, height: 128, channels: 3 };
    let mut rng = Rng::new(3);
    let pred: Vec<f32> = (0..shape.values()).map(|_| rng.uniform(0.0, 1.0) as f32).collect();
    let target: Vec<f32> = (0..shape.values()).map(|_| rng.uniform(0.0, 1.0) as f32).collect();
    let kind = LossKind::default();
    let mut best = f64::INFINITY;
    for _ in 0..10 {
        let t = Instant::now();
        let out = loss::loss(&kind, shape, &pred, &target, None).unwrap();
        best = best.min(t.elapsed().as_secs_f64());
        assert!(out.value.is_finite());
    }
    println!("L1 + 0.2 D-SSIM loss+grad on 256x128x3 f32: best of 10 = {:.2} ms", best * 1e3);
    assert!(best < 0.1, "{best} s");
}
