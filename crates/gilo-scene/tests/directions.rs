//! The octahedral map round-trips to 1e-12 and has the constant area element 4π; the
//! equirectangular convention; and the samplers' moments.

use gilo_core::synthetic::Rng;
use gilo_scene::directions::{
    OCTAHEDRAL_AREA_ELEMENT, equirect_direction, equirect_pixel_solid_angle, sphere_to_square, square_to_sphere,
};
use gilo_scene::sampling::{cosine_hemisphere, stratified, uniform_sphere};

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

#[test]
fn octahedral_map_round_trips_and_preserves_area() {
    let mut rng = Rng::new(3);
    let mut worst: f64 = 0.0;
    for _ in 0..100_000 {
        let (s, t) = (rng.uniform(0.0, 1.0), rng.uniform(0.0, 1.0));
        let d = square_to_sphere(s, t);
        assert!((norm(d) - 1.0).abs() < 1e-12);
        let [s2, t2] = sphere_to_square(d);
        worst = worst.max((s - s2).abs().max((t - t2).abs()));
    }
    assert!(worst < 1e-12, "round trip {worst}");
    // The area element |∂ω/∂s × ∂ω/∂t|, by central differences away from the folds.
    let h = 1e-6;
    for k in 0..2000 {
        let (s, t) = (rng.uniform(0.01, 0.99), rng.uniform(0.01, 0.99));
        let (u, v) = ((2.0 * s - 1.0f64).abs(), (2.0 * t - 1.0f64).abs());
        if (u + v - 1.0).abs() < 1e-3 || u < 1e-3 || v < 1e-3 {
            continue;
        }
        let ds: Vec<f64> =
            (0..3).map(|c| (square_to_sphere(s + h, t)[c] - square_to_sphere(s - h, t)[c]) / (2.0 * h)).collect();
        let dt: Vec<f64> =
            (0..3).map(|c| (square_to_sphere(s, t + h)[c] - square_to_sphere(s, t - h)[c]) / (2.0 * h)).collect();
        let cross = [ds[1] * dt[2] - ds[2] * dt[1], ds[2] * dt[0] - ds[0] * dt[2], ds[0] * dt[1] - ds[1] * dt[0]];
        let area = norm(cross);
        assert!((area / OCTAHEDRAL_AREA_ELEMENT - 1.0).abs() < 1e-6, "sample {k} at ({s}, {t}): {area}");
    }
    assert_eq!(square_to_sphere(0.5, 0.5), [0.0, 0.0, 1.0]);
    assert!((square_to_sphere(0.0, 0.0)[2] + 1.0).abs() < 1e-15);
}

#[test]
fn equirect_convention_and_solid_angles() {
    let (w, h) = (64, 32);
    let top = equirect_direction(0, 0, w, h, 0.0);
    assert!(top[1] > 0.99, "row 0 is the zenith: {top:?}");
    let d = equirect_direction(w / 4, h / 2, w, h, 0.0);
    assert!(d[2] > 0.99, "φ = π/2 is +z: {d:?}");
    let r = equirect_direction(0, h / 2, w, h, 90.0);
    assert!(r[2] > 0.99, "--env-rotate 90 adds 90° to φ: {r:?}");
    let total: f64 = (0..h).map(|j| w as f64 * equirect_pixel_solid_angle(j, w, h)).sum();
    assert!((total - 4.0 * std::f64::consts::PI).abs() < 1e-12);
}

#[test]
fn samplers_have_the_right_moments_and_are_seeded() {
    let mut rng = Rng::new(9);
    let n = 200_000;
    let (mut z2, mut cos_mean) = (0.0, 0.0);
    let normal = [0.6, 0.0, 0.8];
    for _ in 0..n {
        let d = uniform_sphere(rng.uniform(0.0, 1.0), rng.uniform(0.0, 1.0));
        z2 += d[2] * d[2];
        let c = cosine_hemisphere(normal, rng.uniform(0.0, 1.0), rng.uniform(0.0, 1.0));
        assert!((norm(c) - 1.0).abs() < 1e-12);
        cos_mean += c[0] * normal[0] + c[1] * normal[1] + c[2] * normal[2];
    }
    // E[z²] = 1/3 on the sphere; E[cos θ] = 2/3 under the cosine density.
    assert!((z2 / n as f64 - 1.0 / 3.0).abs() < 4e-3);
    assert!((cos_mean / n as f64 - 2.0 / 3.0).abs() < 4e-3);
    let a = stratified(4, 3, &mut Rng::new(5));
    assert_eq!(a, stratified(4, 3, &mut Rng::new(5)));
    for (k, p) in a.iter().enumerate() {
        let (i, j) = (k % 4, k / 4);
        assert!(
            p[0] >= i as f64 / 4.0
                && p[0] < (i + 1) as f64 / 4.0
                && p[1] >= j as f64 / 3.0
                && p[1] < (j + 1) as f64 / 3.0
        );
    }
}
