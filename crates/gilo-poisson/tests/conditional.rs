//! The conditional solve against the closed-form pairs it sums without forming: the shipped
//! kernels of every domain (a hole, a slit's cut faces, thin arms), the demo's 500 random input
//! lobes and a few narrow spikes and wide lobes, unnormalised so that nothing hides a
//! difference, at a size off the kernels' reference grids.

use gilo_core::{CullPolicy, Mixture};
use gilo_poisson::Domain;
use gilo_poisson::boundary::{SpanValues, lobes_1d};
use gilo_poisson::conditional::ConditionalSplat;
use gilo_poisson::demo::random_input;
use gilo_poisson::faces::{FaceBands, pixel_ids};
use gilo_poisson::solve::{SolveMethod, SolveSettings, Solver};
use gilo_raster::cutoff::{Cutoff, DEFAULT_TOLERANCE};
use gilo_raster::render::Backend;
use std::path::Path;

fn shipped(name: &str) -> Mixture {
    let file =
        Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../gilo-cli/data/poisson_{name}_kernel.safetensors"));
    gilo_core::io::read_mixture(&file).expect("a shipped kernel")
}

/// Boundary values with a spike narrower than any kernel lobe's z extent, one wide lobe
/// crossing z = 0 (so its copy matters), and a negative lobe.
fn spikes() -> Mixture {
    let mut g = Mixture::new(1, 1).unwrap();
    g.push(&[0.01], &[0.37], &[0.002f64.powi(2)]).unwrap();
    g.push(&[0.3], &[0.98], &[0.08f64.powi(2)]).unwrap();
    g.push(&[-0.05], &[0.61], &[0.01f64.powi(2)]).unwrap();
    g
}

/// The unnormalised solve without the boundary layer, by pairs and conditionally, so that nothing
/// hides a difference.
fn raw_pairs_and_conditional() -> (SolveSettings, SolveSettings) {
    let pairs = SolveSettings {
        method: SolveMethod::Pairs,
        normalise: false,
        boundary_layer: false,
        ..SolveSettings::exact(Backend::Cpu)
    };
    (pairs, SolveSettings { method: SolveMethod::Conditional, ..pairs })
}

#[test]
fn conditional_solve_matches_the_pairs_it_sums() {
    for name in ["disk", "star", "occluder", "open-curve", "octopus"] {
        let kernel = shipped(name);
        let domain = Domain::builtin(name).unwrap();
        let (pairs, conditional) = raw_pairs_and_conditional();
        let size = (97, 83);
        let a = Solver::new(&kernel, &domain, size, &pairs).unwrap();
        let b = Solver::new(&kernel, &domain, size, &conditional).unwrap();
        for (case, g) in [("500 random lobes", random_input(500, 9).unwrap()), ("spikes", spikes())] {
            let (x, y) = (a.solve(&g).unwrap().image, b.solve(&g).unwrap().image);
            let peak = x.data.iter().fold(0f32, |m, v| m.max(v.abs())) as f64;
            let (mut num, mut den, mut worst) = (0.0, 0.0, 0f64);
            for (p, q) in x.data.iter().zip(&y.data) {
                let d = f64::from(*p) - f64::from(*q);
                num += d * d;
                den += f64::from(*p).powi(2);
                worst = worst.max(d.abs());
            }
            let rel = (num / den).sqrt();
            println!("{name}, {case}: rel L2 {rel:.2e}, worst {:.2e} of the peak", worst / peak);
            assert!(rel < 2e-4 && worst < 5e-4 * peak, "{name}, {case}: rel L2 {rel:e}, worst {worst:e} of {peak}");
        }
    }
}

#[test]
fn conditional_solve_is_the_same_bits_every_run_and_ignores_culling() {
    let kernel = shipped("star");
    let domain = Domain::builtin("star").unwrap();
    let settings = SolveSettings { method: SolveMethod::Conditional, ..SolveSettings::exact(Backend::Cpu) };
    let g = random_input(500, 9).unwrap();
    let first = Solver::new(&kernel, &domain, (64, 64), &settings).unwrap().solve(&g).unwrap().image;
    let again = Solver::new(&kernel, &domain, (64, 64), &settings).unwrap().solve(&g).unwrap().image;
    assert_eq!(first.data, again.data);
    // Culling settings change nothing: no pair is formed.
    let culled = SolveSettings { cull: CullPolicy { mass_eps: Some(1e-3), sigma_k: None }, ..settings };
    let third = Solver::new(&kernel, &domain, (64, 64), &culled).unwrap().solve(&g).unwrap().image;
    assert_eq!(first.data, third.data);
    assert!(first.data.iter().all(|v| v.is_finite()));
}

#[test]
#[ignore = "timing printout"]
fn conditional_timing_split() {
    let kernel = shipped("star");
    let domain = Domain::builtin("star").unwrap();
    let g = random_input(500, 9).unwrap();
    for size in [128u32, 512] {
        let settings = SolveSettings { method: SolveMethod::Conditional, ..SolveSettings::exact(Backend::Cpu) };
        let solver = Solver::new(&kernel, &domain, (size, size), &settings).unwrap();
        for _ in 0..3 {
            let s = solver.solve(&g).unwrap();
            println!("{size}: tables {:.1} ms, splat {:.1} ms", s.seconds.0 * 1e3, s.seconds.1 * 1e3);
        }
    }
}

/// Hard kernel lobes (MATH.md §8) on the square: z nearly a function of x (correlation
/// 1 − 1e-9), a sub-pixel lobe, a negative one, one wrapped across z = 0, one huge and one far
/// off the image; against the pairs, for wide and narrow inputs, and an empty input.
#[test]
fn conditional_solve_handles_hard_lobes() {
    let mut kernel = Mixture::new(3, 1).unwrap();
    let lobe = |k: &mut Mixture, w: f64, m: [f64; 3], sx: f64, sy: f64, sz: f64, rho_xz: f64| {
        let cxz = rho_xz * sx * sz;
        k.push(&[w], &m, &[sx * sx, 0.0, cxz, 0.0, sy * sy, 0.0, cxz, 0.0, sz * sz]).unwrap();
    };
    lobe(&mut kernel, 0.8, [0.1, 0.2, 0.3], 0.2, 0.05, 0.02, 1.0 - 1e-9);
    lobe(&mut kernel, 0.5, [-0.3, 0.4, 0.6], 0.004, 0.003, 0.01, 0.5);
    lobe(&mut kernel, -0.2, [0.0, -0.5, 0.45], 0.3, 0.2, 0.05, -0.7);
    lobe(&mut kernel, 0.3, [0.5, 0.5, 0.995], 0.1, 0.1, 0.02, 0.3);
    lobe(&mut kernel, 0.1, [0.0, 0.0, 0.5], 30.0, 30.0, 0.3, 0.0);
    lobe(&mut kernel, 0.4, [40.0, 40.0, 0.5], 0.1, 0.1, 0.1, 0.0);
    kernel.set_out_dim(Some(2)).unwrap();
    let domain = Domain::builtin("square").unwrap();
    let (pairs, conditional) = raw_pairs_and_conditional();
    let a = Solver::new(&kernel, &domain, (64, 48), &pairs).unwrap();
    let b = Solver::new(&kernel, &domain, (64, 48), &conditional).unwrap();
    for (case, g) in [("500 random lobes", random_input(500, 3).unwrap()), ("spikes", spikes())] {
        let (x, y) = (a.solve(&g).unwrap().image, b.solve(&g).unwrap().image);
        let peak = x.data.iter().fold(0f32, |m, v| m.max(v.abs()));
        let worst = x.data.iter().zip(&y.data).fold(0f32, |m, (p, q)| m.max((p - q).abs()));
        println!("hard lobes, {case}: worst {:.2e} of the peak {peak:.3}", worst / peak);
        assert!(y.data.iter().all(|v| v.is_finite()) && worst <= 5e-4 * peak, "{case}: {worst} of {peak}");
    }
    let empty = b.solve(&Mixture::new(1, 1).unwrap()).unwrap().image;
    assert!(empty.data.iter().all(|&v| v == 0.0));
}

/// The cost model behind `auto` (`SplatWork`) counts what the pairs would splat: exactly the
/// kept pairs of the apply under each culling policy, and their footprints, against the output
/// lobes' own cutoff ellipses (within the image). And
/// `auto` solves exactly as the method it names.
#[test]
fn the_cost_model_counts_the_pairs_the_apply_keeps_and_auto_solves_as_the_method_it_names() {
    let cutoff = Cutoff::from_tolerance(DEFAULT_TOLERANCE).unwrap();
    for name in ["star", "open-curve"] {
        let kernel = shipped(name);
        let domain = Domain::builtin(name).unwrap();
        let size = (97u32, 83u32);
        let frame = domain.grid(size.0, size.1).unwrap();
        let interior = domain.interior(&frame);
        let faces = FaceBands::of_kernel(&kernel, &domain).unwrap();
        let ids = pixel_ids(faces.as_ref(), &domain, &frame, &interior);
        let splat = ConditionalSplat::new(&kernel, &domain, &frame, faces.as_ref(), ids).unwrap();
        let [hx, hy] = frame.pixel_size();
        let wide = lobes_1d(&[(1.0, 0.3, 0.1)]).unwrap();
        for (case, g) in [("spikes", spikes()), ("4 random lobes", random_input(4, 9).unwrap()), ("a wide lobe", wide)]
        {
            let values = SpanValues::new(&g, &domain.z_spans()).unwrap();
            for cull in [
                CullPolicy::NONE,
                CullPolicy { mass_eps: Some(1e-6), sigma_k: None },
                CullPolicy { mass_eps: None, sigma_k: Some(3.0) },
            ] {
                let work = splat.work(&values, &cull).unwrap();
                let settings = SolveSettings { method: SolveMethod::Pairs, cull, ..raw_pairs_and_conditional().0 };
                let output = Solver::new(&kernel, &domain, size, &settings).unwrap().solve(&g).unwrap().output;
                // Each output lobe's cutoff ellipse: whole, and at most its bounding box within the
                // image. The estimate clips the kernel lobe's box instead (the output lobe's mean moves
                // by the conditioning), so it lies about between.
                let (mut whole, mut clipped) = (0.0, 0.0);
                for l in output.lobes() {
                    let (sxx, syy) = (l.cov[0] / (hx * hx), l.cov[3] / (hy * hy));
                    let det = sxx * syy - (l.cov[1] / (hx * hy)).powi(2);
                    let c = frame.to_pixel([l.mean[0], l.mean[1]]);
                    let clip = |c: f64, r: f64, n: u32| ((c + r).min(f64::from(n)) - (c - r).max(0.0)).max(0.0);
                    let (rx, ry) = ((cutoff.q_cut * sxx).sqrt(), (cutoff.q_cut * syy).sqrt());
                    let area = std::f64::consts::PI * cutoff.q_cut * det.sqrt();
                    whole += area;
                    clipped += area.min(clip(c[0], rx, size.0) * clip(c[1], ry, size.1));
                }
                let (counted, kept) = (work.pair_lobes, output.len() as f64);
                println!(
                    "{name}, {case}, {cull:?}: {counted} of {kept} pairs counted, {:.3e} pixels in [{clipped:.3e}, {whole:.3e}]",
                    work.pair_pixels
                );
                assert_eq!(counted, kept, "{name}, {case}, {cull:?}: pairs counted");
                let estimate = work.pair_pixels;
                assert!(
                    estimate >= 0.9 * clipped && estimate <= 1.0001 * whole,
                    "{name}, {case}, {cull:?}: {estimate} pixels, not in [{clipped}, {whole}]"
                );
            }
            let auto = Solver::new(&kernel, &domain, size, &SolveSettings::exact(Backend::Cpu)).unwrap();
            let method = auto.method_for(&g).unwrap();
            let named =
                Solver::new(&kernel, &domain, size, &SolveSettings { method, ..SolveSettings::exact(Backend::Cpu) })
                    .unwrap();
            assert_eq!(auto.solve(&g).unwrap().image.data, named.solve(&g).unwrap().image.data, "{name}, {case}");
            println!("{name}, {case}: auto takes {}", method.name());
        }
    }
}
