//! Environment fits: energy within ±1% per channel and the brightest direction within one
//! texel, on the four shared maps and on unseen synthetic maps made here (a night sky of ~20
//! coloured stars, a sunrise on the equirect seam, an interior); the mass kept by lobes that
//! straddle the octahedral edges, against Monte Carlo; the exact cell masses against quadrature.

use gilo_core::Mixture;
use gilo_core::synthetic::Rng;
use gilo_image::Image;
use gilo_prt::envfit::{
    EnvFitOptions, box_masses, fit_env, fold_distance_texels, fold_into_square, mass_in_square, octahedral_folding,
};
use gilo_prt::envsample::EnvSampler;
use gilo_prt::synthetic_env::{interior, night_sky, sunrise};
use gilo_scene::directions::square_to_sphere;
use std::f64::consts::PI;

const MAPS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data/envmaps");

/// The shared map downsampled (box) to 256×128.
fn shared(name: &str) -> Image {
    let img = Image::read(std::path::Path::new(&format!("{MAPS}/{name}.exr"))).unwrap();
    gilo_fit::quality::box_downsample(&img, 256, 128).unwrap()
}

fn check_fit(name: &str, image: &Image, rotation: f64, gaussians: usize, res: usize, iterations: usize) {
    let options = EnvFitOptions { gaussians, res, iterations, linear_iterations: iterations / 2, seed: 1 };
    let fit = fit_env(image, rotation, &options, &mut |_| {}).unwrap();
    let s = &fit.stats;
    // The energy by an independent route: the map's exact integral against the written
    // mixture's mass inside the square, each lobe's by Monte Carlo.
    let map = EnvSampler::new(image, rotation).unwrap().integral();
    let mc = monte_carlo_mass(&fit.mixture, 20_000, 7);
    for c in 0..3 {
        let rel = 4.0 * PI * mc[c] / map[c] - 1.0;
        assert!(rel.abs() < 0.01, "{name} N={gaussians} channel {c}: energy {rel:+.4} (MC), stats {s:?}");
        assert!(s.energy_error[c].abs() < 1e-6, "{name} N={gaussians}: {s:?}");
    }
    assert!(s.brightest_distance_texels <= 1.0, "{name} N={gaussians}: brightest {s:?}");
    assert!(s.lobes <= gaussians && s.rel_l2.is_finite(), "{name}: {s:?}");
}

/// `Σ_k w_k P_k([0, 1]²)` with each `P_k` from `n` samples of lobe k.
fn monte_carlo_mass(m: &Mixture, n: usize, seed: u64) -> Vec<f64> {
    let mut rng = Rng::new(seed);
    let mut total = vec![0.0; m.channels()];
    for l in m.lobes() {
        let (a, b, d) =
            (l.cov[0].sqrt(), l.cov[1] / l.cov[0].sqrt(), (l.cov[3] - l.cov[1] * l.cov[1] / l.cov[0]).max(0.0).sqrt());
        let mut inside = 0usize;
        for _ in 0..n {
            let (z1, z2) = gaussian_pair(&mut rng);
            let (s, t) = (l.mean[0] + a * z1, l.mean[1] + b * z1 + d * z2);
            inside += ((0.0..=1.0).contains(&s) && (0.0..=1.0).contains(&t)) as usize;
        }
        for (o, w) in total.iter_mut().zip(l.weight) {
            *o += w * inside as f64 / n as f64;
        }
    }
    total
}

/// Two independent standard normals (Box–Muller).
fn gaussian_pair(rng: &mut Rng) -> (f64, f64) {
    let (u, v) = (rng.uniform(f64::MIN_POSITIVE, 1.0), rng.uniform(0.0, 1.0));
    let r = (-2.0 * u.ln()).sqrt();
    (r * (2.0 * PI * v).cos(), r * (2.0 * PI * v).sin())
}

#[test]
fn unseen_synthetic_maps_keep_energy_and_the_brightest_direction() {
    for (name, image) in
        [("night", night_sky().unwrap()), ("sunrise", sunrise().unwrap()), ("interior", interior().unwrap())]
    {
        for n in [3, 20, 100] {
            check_fit(name, &image, 0.0, n, 32, 300);
        }
    }
}

#[test]
fn shared_maps_keep_energy_and_the_brightest_direction() {
    for name in ["city", "courtyard", "forest", "studio"] {
        let image = shared(name);
        for n in [3, 20, 100] {
            check_fit(name, &image, 30.0, n, 32, 300);
        }
    }
}

#[test]
fn lobes_straddling_the_octahedral_edges_keep_their_mass() {
    // Lobes centred on each edge and at a corner, correlated; the folding adds their images, so
    // the mass inside the square is the whole lobe's (by Monte Carlo and by the exact cells).
    let spec = gilo_fit::slice::SliceSpec::marginal(2, &[0, 1]).unwrap().folded(octahedral_folding()).unwrap();
    for (mean, cov) in [
        ([1.0, 0.3], [0.004, 0.001, 0.001, 0.002]),
        ([0.0, 0.8], [0.002, -0.0015, -0.0015, 0.003]),
        ([0.6, 0.0], [0.01, 0.0, 0.0, 0.001]),
        ([0.2, 1.0], [0.003, 0.002, 0.002, 0.004]),
        ([1.0, 1.0], [0.005, 0.0, 0.0, 0.005]),
    ] {
        let mut one = Mixture::new(2, 1).unwrap();
        one.push(&[1.0], &mean, &cov).unwrap();
        let plain = mass_in_square(&one).unwrap()[0];
        assert!(plain < 0.8, "{mean:?}: the lobe alone loses mass outside the square ({plain})");
        let folded = gilo_fit::slice::slice_forward(&one, &spec).unwrap().0;
        let exact = mass_in_square(&folded).unwrap()[0];
        let mc = monte_carlo_mass(&folded, 200_000, 9)[0];
        assert!((exact - 1.0).abs() < 1e-6, "{mean:?}: exact {exact}");
        assert!((mc - 1.0).abs() < 0.01, "{mean:?}: Monte Carlo {mc}");
        // The folded radiance is continuous across the edge: the value just inside equals the
        // value at the glued point on the sphere (the same direction from the other side).
        let inside = [mean[0].clamp(1e-4, 1.0 - 1e-4), mean[1].clamp(1e-4, 1.0 - 1e-4)];
        let across = fold_into_square([2.0 * mean[0] - inside[0], 2.0 * mean[1] - inside[1]]);
        let (a, b) = (square_to_sphere(inside[0], inside[1]), square_to_sphere(across[0], across[1]));
        let angle = (a[0] * b[0] + a[1] * b[1] + a[2] * b[2]).clamp(-1.0, 1.0).acos();
        let (ga, gb) = (folded.eval(&inside).unwrap()[0], folded.eval(&across).unwrap()[0]);
        assert!(angle < 1e-2 && (ga - gb).abs() < 1e-3 * ga.abs().max(1.0), "{mean:?}: {ga} vs {gb}, {angle} rad");
    }
}

#[test]
fn cell_masses_match_quadrature_for_narrow_correlated_lobes() {
    let res = 8;
    for (mean, cov) in [([0.31, 0.62], [1e-4, 8e-5, 8e-5, 9e-5]), ([0.5, 0.5], [0.02, -0.01, -0.01, 0.03])] {
        let mut cells = vec![0.0; res * res];
        box_masses(&mean, &cov, res, 1.0, &mut cells);
        let det: f64 = cov[0] * cov[3] - cov[1] * cov[1];
        let density = |p: &[f64]| {
            let (x, y) = (p[0] - mean[0], p[1] - mean[1]);
            let q = (cov[3] * x * x - 2.0 * cov[1] * x * y + cov[0] * y * y) / det;
            (-0.5 * q).exp() / (2.0 * PI * det.sqrt())
        };
        for k in [0, 19, 20, 27, 36, 63] {
            let (i, j) = (k % res, k / res);
            let h = 1.0 / res as f64;
            let lo = [i as f64 * h, j as f64 * h];
            let reference =
                gilo_core::quadrature::integrate_box(&mut |p| density(p), &lo, &[lo[0] + h, lo[1] + h], 64, 10);
            assert!((cells[k] - reference).abs() < 1e-9, "cell {k}: {} vs {reference}", cells[k]);
        }
    }
    assert_eq!(fold_distance_texels((0, 3), (0, 4), 8), 1.0);
    // Across the left edge, (0, 2) borders (0, 5).
    assert!((fold_distance_texels((0, 2), (0, 5), 8) - 1.0).abs() < 1e-12);
}

#[test]
fn relighting_with_the_fitted_mixture_matches_the_map_within_the_fit_error() {
    use gilo_core::io::Shard;
    use gilo_prt::operator::{FitOptions, octahedral_env, prepare_env, prepare_env_mixture, project, relight};
    use gilo_prt::transport::{Transport, TransportOptions, compute_transport};
    use gilo_prt::{Method, PrtScene};
    let scene = PrtScene::plane_occluders(4, None).unwrap();
    let opts = TransportOptions { res: 8, bounces: 0, spp: 2, bounce_rays: 8, seed: 7 };
    let run = compute_transport(&scene, &opts, Shard::WHOLE, "test", Some(4), None, &|_| {}).unwrap();
    let (t, prov) = (Transport::from_set(&run.set).unwrap(), run.set.provenance);
    let image = sunrise().unwrap();
    let fit = fit_env(
        &image,
        40.0,
        &EnvFitOptions { gaussians: 100, res: 32, iterations: 300, linear_iterations: 150, seed: 1 },
        &mut |_| {},
    )
    .unwrap();
    // The fit's error on the operator's grid.
    let (g, l) = (gilo_prt::envfit::texel_means(&fit.mixture, 8).unwrap(), octahedral_env(&image, 40.0, 8).unwrap());
    let err: [f64; 3] =
        std::array::from_fn(|c| g.iter().zip(&l).map(|(a, b)| (a[c] - b[c]).powi(2)).sum::<f64>().sqrt());
    let none = FitOptions { iterations: 0, seed: 0 };
    for method in [Method::Exact, Method::Sh(3)] {
        let op = project(t.clone(), prov.clone(), method, none, &|_| {}).unwrap();
        let by_map = relight(&op, &prepare_env(&op, &image, 40.0).unwrap()).unwrap();
        let by_fit = relight(&op, &prepare_env_mixture(&op, &fit.mixture).unwrap()).unwrap();
        let (mut diff, mut total) = (0.0, 0.0);
        for (v, (a, b)) in by_fit.iter().zip(&by_map).enumerate() {
            for c in 0..3 {
                diff += (a[c] - b[c]).abs();
                total += b[c].abs();
                if method == Method::Exact {
                    // Cauchy–Schwarz: |Σ T_k (g_k − L_k)| / R² ≤ ‖T‖ ‖g − L‖ / R².
                    let norm = t.vertex(v).chunks_exact(t.channels).map(|x| (x[c.min(t.channels - 1)] as f64).powi(2));
                    let bound = norm.sum::<f64>().sqrt() * err[c] / 64.0;
                    assert!((a[c] - b[c]).abs() <= bound * (1.0 + 1e-9) + 1e-12, "vertex {v}: {a:?} vs {b:?}");
                }
            }
        }
        assert!(diff / total < 0.05, "{method}: mean relative difference {}", diff / total);
    }
}
