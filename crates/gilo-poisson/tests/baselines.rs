//! Fixed-basis baselines on the disk: error against the closed form falls as K grows; float
//! counts; full-K Haar is exact.

use gilo_image::Image;
use gilo_poisson::baselines::gauss1d::Gaussians1d;
use gilo_poisson::baselines::haar::HaarTopK;
use gilo_poisson::baselines::{VertexBaseline, VertexField};
use gilo_poisson::disk::closed_form_image;
use gilo_poisson::{Domain, ReferenceVolume};
use std::f64::consts::TAU;

fn g(z: f64) -> f64 {
    0.2 + (TAU * z).cos().max(0.0) + 1.5 * (-(z - 0.62f64).powi(2) / 0.002).exp()
}

fn reference() -> ReferenceVolume {
    gilo_poisson::reference::harmonic_measure(&Domain::builtin("disk").unwrap(), 24, 24, 64, 1500, 21).unwrap()
}

/// Relative L2 error over the pixels with `r ≤ 0.9`.
fn rel_l2(a: &Image, exact: &Image) -> f64 {
    gilo_poisson::disk::rel_l2_within(a, exact, 0.9).unwrap()
}

#[test]
fn errors_fall_as_k_grows_and_floats_are_counted() {
    let r = reference();
    let exact = closed_form_image(&g, 24, 24).unwrap();
    let floor = rel_l2(&r.integrate(&g), &exact);
    let (nx, ny) = (9, 9);
    let haar: Vec<f64> = [1, 4, 16]
        .iter()
        .map(|&k| {
            let b = HaarTopK::build(&r, nx, ny, k).unwrap();
            assert_eq!(b.floats(), nx * ny * 2 * k);
            rel_l2(&b.solve(&g), &exact)
        })
        .collect();
    let gauss: Vec<f64> = [1, 2, 4]
        .iter()
        .map(|&k| {
            let b = Gaussians1d::build(&r, nx, ny, k).unwrap();
            assert_eq!(b.floats(), nx * ny * 3 * k);
            rel_l2(&b.solve(&g), &exact)
        })
        .collect();
    eprintln!("reference rel L2 {floor:.4}; haar K=1,4,16: {haar:.4?}; gauss K=1,2,4: {gauss:.4?}");
    assert!(haar.windows(2).all(|w| w[1] < w[0]), "haar {haar:?}");
    assert!(gauss.windows(2).all(|w| w[1] < w[0]), "gauss {gauss:?}");
}

#[test]
fn full_haar_reproduces_the_sampled_reference() {
    let r = reference();
    let (field, columns) = VertexField::sample(&r, 5, 7).unwrap();
    let b = HaarTopK::build(&r, 5, 7, r.z_bins).unwrap();
    let gw = field.weighted_g(&g);
    let direct: Vec<f64> = columns.iter().map(|c| c.iter().zip(&gw).map(|(p, w)| p * w).sum()).collect();
    let via = b.vertex_values(&gw);
    for (a, v) in direct.iter().zip(&via) {
        assert!((a - v).abs() < 1e-5 * (1.0 + a.abs()), "{a} vs {v}");
    }
    let col = b.reconstruct(12);
    assert!(col.iter().zip(&columns[12]).all(|(a, c)| (a - c).abs() < 1e-4 * (1.0 + c.abs())));
    let img = b.solve(&g);
    assert!(img.data.iter().zip(&r.mask).all(|(u, m)| u.is_finite() && (*m != 0.0 || *u == 0.0)));
    assert!(HaarTopK::build(&r, 1, 7, 2).is_err());
    assert!(Gaussians1d::build(&r, 5, 7, 0).is_err());
}
