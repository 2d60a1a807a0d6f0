//! The exact solutions used to check kernels: each function is harmonic (its five-point
//! Laplacian vanishes to O(h²)), its boundary values read back as the function on the boundary,
//! and its image is the function inside the domain and 0 outside.

use gilo_poisson::Domain;
use gilo_poisson::boundary::SpanValues;
use gilo_poisson::harmonic::{Harmonic, pixel_errors};

#[test]
fn every_test_function_is_harmonic() {
    let h = 1e-3;
    for f in Harmonic::ALL {
        for p in [[0.3, -0.2], [-0.7, 0.5], [0.05, 0.9]] {
            let lap = (f.eval([p[0] + h, p[1]])
                + f.eval([p[0] - h, p[1]])
                + f.eval([p[0], p[1] + h])
                + f.eval([p[0], p[1] - h])
                - 4.0 * f.eval(p))
                / (h * h);
            assert!(lap.abs() < 1e-4, "{}: Δf = {lap} at {p:?}", f.name());
        }
    }
}

#[test]
fn boundary_values_read_back_as_the_function_on_every_curve() {
    let d = Domain::builtin("occluder").unwrap();
    let spans = d.z_spans();
    for f in Harmonic::ALL {
        let g = SpanValues::new(&f.boundary_values(&d, 2048).unwrap(), &spans).unwrap();
        let peak = (0..400).map(|k| f.eval(d.point_at((k as f64 + 0.5) / 400.0)).abs()).fold(0.0, f64::max);
        for k in 0..400 {
            let z = (k as f64 + 0.25) / 400.0;
            let err = (g.eval(z) - f.eval(d.point_at(z))).abs();
            assert!(err < 0.02 * peak, "{} at z = {z}: g = {}, f = {}", f.name(), g.eval(z), f.eval(d.point_at(z)));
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
        let want = if inside { Harmonic::Cubic.eval(grid.centre_of(p)) as f32 } else { 0.0 };
        assert_eq!(img.data[p], want);
    }
    let e = pixel_errors(&img, &img, &mask).unwrap();
    assert_eq!((e.rel_l2, e.worst), (0.0, 0.0));
}
