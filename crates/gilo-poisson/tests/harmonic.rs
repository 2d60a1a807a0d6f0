//! The exact solutions used to check kernels: each function is harmonic (its five-point
//! Laplacian vanishes to O(h²)), its boundary values read back as the function on the boundary,
//! and its image is the function inside the domain and 0 outside.

use gilo_poisson::Domain;
use gilo_poisson::boundary::SpanValues;
use gilo_poisson::harmonic::{Harmonic, pixel_errors};

#[test]
fn every_test_function_is_harmonic() {
    let h = 1e-3;
    let d = Domain::builtin("open-curve").unwrap();
    assert_eq!(Harmonic::on(&d).last(), Some(&Harmonic::SlitAngle));
    assert_eq!(Harmonic::on(&Domain::builtin("occluder").unwrap()), Harmonic::ALL.to_vec());
    for f in Harmonic::on(&d) {
        for p in [[0.3, -0.2], [-0.7, 0.5], [0.05, 0.9], [0.0, -0.05], [0.7, 0.2]] {
            let lap = (f.eval(&d, [p[0] + h, p[1]])
                + f.eval(&d, [p[0] - h, p[1]])
                + f.eval(&d, [p[0], p[1] + h])
                + f.eval(&d, [p[0], p[1] - h])
                - 4.0 * f.eval(&d, p))
                / (h * h);
            assert!(lap.abs() < 1e-4, "{}: Δf = {lap} at {p:?}", f.name());
        }
    }
}

/// The slit angle jumps by exactly 1 across the slit, is continuous past its tips, and each
/// face's boundary samples take their own side's value.
#[test]
fn the_slit_angle_jumps_by_one_across_the_slit_and_its_faces_read_their_side() {
    let d = Domain::builtin("open-curve").unwrap();
    let f = Harmonic::SlitAngle;
    // The slit y = −0.1 + 0.3 sin(πx/1.2) (at its vertices x = −0.6 + 1.2k/32); its upper face is on
    // the left of increasing x.
    for x in [-0.375, 0.0, 0.375] {
        let y = -0.1 + 0.3 * (std::f64::consts::PI * x / 1.2).sin();
        let jump = f.eval(&d, [x, y + 1e-7]) - f.eval(&d, [x, y - 1e-7]);
        assert!((jump - 1.0).abs() < 1e-5, "jump {jump} at x = {x}");
    }
    // Past the tips (x = ±0.6) the function is continuous across the slit's line.
    let (a, b) = (f.eval(&d, [0.8, 0.2 + 1e-7]), f.eval(&d, [0.8, 0.2 - 1e-7]));
    assert!((a - b).abs() < 1e-5);
    let samples = f.boundary_samples(&d, 4096);
    let spans = d.z_spans();
    let slit = spans[1];
    for &(z, v) in &samples {
        if z <= slit.lo + 0.02 || z >= slit.hi - 0.02 || (z - 0.5 * (slit.lo + slit.hi)).abs() < 0.02 {
            continue;
        }
        let p = d.point_at(z);
        let upper = z < 0.5 * (slit.lo + slit.hi);
        let side = f.eval(&d, [p[0], p[1] + if upper { 1e-6 } else { -1e-6 }]);
        assert!((v - side).abs() < 1e-4, "z {z}: sample {v}, its side {side}");
    }
    // The two faces differ by the jump at the same point.
    let mid_a = samples.iter().find(|s| s.0 > slit.lo + 0.25 * slit.period()).unwrap().1;
    let mid_b = samples.iter().rev().find(|s| s.0 < slit.hi - 0.25 * slit.period()).unwrap().1;
    assert!((mid_a - mid_b - 1.0).abs() < 0.01, "faces {mid_a} and {mid_b}");
}

#[test]
fn boundary_values_read_back_as_the_function_on_every_curve() {
    let d = Domain::builtin("occluder").unwrap();
    let spans = d.z_spans();
    for f in Harmonic::ALL {
        let g = SpanValues::new(&f.boundary_values(&d, 2048).unwrap(), &spans).unwrap();
        let peak = (0..400).map(|k| f.eval(&d, d.point_at((k as f64 + 0.5) / 400.0)).abs()).fold(0.0, f64::max);
        for k in 0..400 {
            let z = (k as f64 + 0.25) / 400.0;
            let err = (g.eval(z) - f.eval(&d, d.point_at(z))).abs();
            assert!(err < 0.02 * peak, "{} at z = {z}: g = {}, f = {}", f.name(), g.eval(z), f.eval(&d, d.point_at(z)));
        }
    }
}

#[test]
fn exact_image_is_the_function_inside_and_zero_outside() {
    let d = Domain::builtin("star").unwrap();
    let (w, h) = (40, 40);
    let grid = d.grid(w, h).unwrap();
    let mask = d.interior(&grid);
    let img = Harmonic::Cubic.exact_image(&d, w, h).unwrap();
    for (p, &inside) in mask.iter().enumerate() {
        let want = if inside { Harmonic::Cubic.eval(&d, grid.centre_of(p)) as f32 } else { 0.0 };
        assert_eq!(img.data[p], want);
    }
    let e = pixel_errors(&img, &img, &mask).unwrap();
    assert_eq!((e.rel_l2, e.worst), (0.0, 0.0));
}
