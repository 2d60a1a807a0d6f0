//! The inverse problem: the closed-form gradient against finite differences, and recovery of
//! boundary values from a target produced by the (independent) forward solve.

use gilo_core::{Mixture, synthetic::Rng};
use gilo_poisson::Domain;
use gilo_poisson::inverse::{InverseOptions, InverseProblem, solve_inverse};
use gilo_poisson::solve::{SolveSettings, solve};
use gilo_raster::render::Backend;

/// A ring kernel on the disk: boundary parameter z maps to lobes near radius 0.75 at angle 2πz.
fn ring_kernel() -> Mixture {
    let mut k = Mixture::new_kernel(3, 2, 1).unwrap();
    let n = 40;
    for i in 0..n {
        let z = (i as f64 + 0.5) / n as f64;
        let (c, s) = ((std::f64::consts::TAU * z).cos(), (std::f64::consts::TAU * z).sin());
        let j = [-0.75 * std::f64::consts::TAU * s, 0.75 * std::f64::consts::TAU * c];
        let syy = (1.0 / n as f64).powi(2);
        let cov = [
            0.01 + j[0] * j[0] * syy,
            j[0] * j[1] * syy,
            j[0] * syy,
            j[0] * j[1] * syy,
            0.01 + j[1] * j[1] * syy,
            j[1] * syy,
            j[0] * syy,
            j[1] * syy,
            syy,
        ];
        k.push(&[1.0 / n as f64 * 8.0], &[0.75 * c, 0.75 * s, z], &cov).unwrap();
    }
    k
}

fn boundary(spec: &[(f64, f64, f64)]) -> Mixture {
    gilo_poisson::boundary::lobes_1d(spec).unwrap()
}

#[test]
fn inverse_gradient_matches_finite_differences() {
    let (kernel, domain) = (ring_kernel(), Domain::builtin("disk").unwrap());
    let target = solve(&kernel, &boundary(&[(1.0, 0.3, 0.08)]), &domain, (32, 32), &SolveSettings::exact(Backend::Cpu))
        .unwrap()
        .image;
    let k = 3;
    let mut rng = Rng::new(3);
    let p: Vec<f64> = (0..3 * k)
        .map(|e| match e / k {
            0 => rng.uniform(0.2, 1.0),
            1 => rng.uniform(0.1, 0.9),
            _ => rng.uniform(0.05, 0.15f64).ln(),
        })
        .collect();
    let problem = InverseProblem::new(&kernel, &domain, &target, k, Backend::Cpu).unwrap();
    let (_, grad) = problem.loss_and_grad(&p).unwrap();
    for trial in 0..4 {
        let dir: Vec<f64> = (0..p.len()).map(|_| rng.uniform(-1.0, 1.0)).collect();
        let slope: f64 = grad.iter().zip(&dir).map(|(g, d)| g * d).sum();
        let at = |h: f64| {
            let q: Vec<f64> = p.iter().zip(&dir).map(|(x, d)| x + h * d).collect();
            problem.loss_and_grad(&q).unwrap().0
        };
        let numeric = (at(1e-4) - at(-1e-4)) / 2e-4;
        assert!((numeric - slope).abs() <= 0.02 * numeric.abs().max(1e-9), "trial {trial}: {slope:e} vs {numeric:e}");
    }
}

#[test]
fn inverse_recovers_boundary_values_from_a_target_solution() {
    let (kernel, domain) = (ring_kernel(), Domain::builtin("disk").unwrap());
    let truth = boundary(&[(1.0, 0.25, 0.06), (-0.5, 0.6, 0.05), (0.7, 0.97, 0.04)]);
    let target = solve(&kernel, &truth, &domain, (48, 48), &SolveSettings::exact(Backend::Cpu)).unwrap().image;
    let mut previous = f64::INFINITY;
    for iterations in [0, 60] {
        let start = std::time::Instant::now();
        let (g, history) =
            solve_inverse(&kernel, &domain, &target, &InverseOptions { lobes: 16, iterations, ..Default::default() })
                .unwrap();
        let seconds = start.elapsed().as_secs_f64();
        assert_eq!(history.len(), iterations + 1);
        let got = solve(&kernel, &g, &domain, (48, 48), &SolveSettings::exact(Backend::Cpu)).unwrap().image;
        let rel = gilo_image::metrics::rel_l2(&got, &target, None).unwrap();
        println!("inverse: rel L2 of u {rel:.4} after {iterations} Adam iterations in {seconds:.2} s");
        assert!(rel < 0.06, "u matches the target: {rel}");
        // Refinement keeps the best parameters seen, so it never loses to the least-squares start.
        assert!(rel <= previous * (1.0 + 1e-6), "{rel} after refinement, {previous} before");
        previous = rel;
    }
}
