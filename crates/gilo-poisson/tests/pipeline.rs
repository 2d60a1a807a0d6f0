//! The Poisson pipeline end to end on the disk: WoS reference → 3D kernel fit → closed-form solve
//! for boundary conditions not used in fitting, against the closed-form Poisson integral over
//! r ≤ 0.95; culling keeps the error within its recorded bound; the WoS baseline agrees.

use gilo_core::{CullPolicy, Mixture};
use gilo_fit::fit::Budget;
use gilo_image::Filter;
use gilo_image::Image;
use gilo_poisson::boundary::{SpanValues, held_out_cases, lobes_1d};
use gilo_poisson::domain::ZSpan;
use gilo_poisson::kernel::{fit_config, fit_kernel, kernel_domain};
use gilo_poisson::solve::{DEFAULT_BUDGET, SolveMethod, SolveSettings, solve};
use gilo_poisson::{Domain, WosOptions, disk, wos};
use gilo_raster::render::Backend;
use std::sync::atomic::AtomicBool;

const N: u32 = 64;

/// Relative L2 of `u` against the closed form over pixels with r ≤ 0.95.
fn disk_error(u: &Image, g: &Mixture) -> f64 {
    let values = SpanValues::new(g, &[ZSpan::WHOLE_CLOSED]).unwrap();
    let f = |z: f64| values.eval(z);
    let exact = disk::closed_form_image(&f, N, N).unwrap();
    disk::rel_l2_within(u, &exact, 0.95).unwrap()
}

#[test]
fn disk_pipeline_against_the_closed_form() {
    let domain = Domain::builtin("disk").unwrap();
    // Pixel averages at 48², solved at 64²: the solve samples between the reference's pixels.
    let opts = WosOptions::for_domain(&domain).with_footprint(Filter::Pixel);
    let reference = gilo_poisson::reference::harmonic_measure_with(&domain, 48, 48, 32, 1000, 1, &opts).unwrap();
    let config = fit_config(Budget::Lobes(300), 800, 1, reference.z_bins);
    let (kernel, eval) =
        fit_kernel(&domain, &reference, config, Backend::Cpu, &AtomicBool::new(false), &mut |_| {}).unwrap();
    assert_eq!((kernel.dim(), kernel.out_dim(), kernel.len()), (3, Some(2), 300));
    assert_eq!(kernel_domain(&kernel).unwrap().bbox(), domain.bbox());
    let cases = held_out_cases().unwrap();
    let exact = SolveSettings::exact(Backend::Cpu);
    // Culled pairs and the rasteriser's default budget: both must leave the error where it was.
    let fast = SolveSettings {
        method: SolveMethod::Pairs,
        cull: CullPolicy { mass_eps: Some(1e-6), sigma_k: None },
        budget: Some(DEFAULT_BUDGET),
        ..exact
    };
    for (name, g) in &cases {
        let s = solve(&kernel, g, &domain, (N, N), &exact).unwrap();
        let err = disk_error(&s.image, g);
        let raw = solve(&kernel, g, &domain, (N, N), &SolveSettings { normalise: false, ..exact }).unwrap();
        let err_raw = disk_error(&raw.image, g);
        let culled = solve(&kernel, g, &domain, (N, N), &fast).unwrap();
        let err_culled = disk_error(&culled.image, g);
        println!(
            "{name}: rel L2 {err:.4} (unnormalised {err_raw:.4}; culled with budget {err_culled:.4}, kept {}/{}); \
             kernel PSNR {:.2} dB; apply {:.2e} s, splat {:.2e} s",
            culled.stats.pairs_kept, culled.stats.pairs_total, eval.psnr_db, s.seconds.0, s.seconds.1
        );
        assert!(err.is_finite() && err < 0.08, "{name}: rel L2 {err}");
        assert!((err_culled - err).abs() < 0.01, "{name}: culling changed the error {err} → {err_culled}");
    }
    // The Monte Carlo baseline agrees with the closed form to within its noise.
    let g = &cases[0].1;
    let values = SpanValues::new(g, &domain.z_spans()).unwrap();
    let f = |z: f64| values.eval(z);
    let mc = wos::solve(&domain, &f, N, N, 64, 2).unwrap();
    let mc_err = disk_error(&mc.image, g);
    println!("WoS 64 walks/pixel: rel L2 {mc_err:.4} in {:.3} s", mc.stats.seconds);
    assert!(mc_err < 0.2);
}

#[test]
fn periodic_wrap_makes_a_lobe_at_z_0_act_near_z_1() {
    // A kernel of lobes narrow in z (σz = 0.02) at z = 0.05, 0.5, 0.95, optionally with one broad
    // in z (σz = 0.3) at 0.9.
    let kernel = |broad: bool| {
        let mut k = Mixture::new_kernel(3, 2, 1).unwrap();
        let zs: &[(f64, f64)] = if broad { &[(0.9, 0.3)] } else { &[(0.05, 0.02), (0.5, 0.02), (0.95, 0.02)] };
        for &(z, sz) in zs {
            k.push(&[1.0], &[0.0, 0.0, z], &[0.1, 0.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0, sz * sz]).unwrap();
        }
        k
    };
    let whole = [ZSpan::WHOLE_CLOSED];
    let g = SpanValues::new(&lobes_1d(&[(1.0, 0.01, 0.03)]).unwrap(), &whole).unwrap();
    let wrapped = g.input_for(0, &kernel(false)).unwrap();
    assert_eq!(wrapped.len(), 2);
    assert!((wrapped.lobe(1).mean[0] - 1.01).abs() < 1e-12);
    assert!((g.eval(0.99) - g.eval(-0.01)).abs() < 1e-12);
    // A narrow lobe mid-way needs no copy against narrow kernel lobes, but both against a lobe
    // broad in z, however narrow the input is.
    let mid = SpanValues::new(&lobes_1d(&[(1.0, 0.5, 0.01)]).unwrap(), &whole).unwrap();
    assert_eq!(mid.input_for(0, &kernel(false)).unwrap().len(), 1);
    assert_eq!(mid.input_for(0, &kernel(true)).unwrap().len(), 3);
}

#[test]
fn boundary_samples_fit_and_bad_csv_is_rejected() {
    let samples: Vec<(f64, f64)> = (0..200)
        .map(|k| {
            let z = k as f64 / 200.0;
            (z, (std::f64::consts::TAU * z).cos())
        })
        .collect();
    let whole = [ZSpan::WHOLE_CLOSED];
    let g = SpanValues::new(&gilo_poisson::boundary::fit_samples(&samples, &whole, 32).unwrap(), &whole).unwrap();
    for &(z, v) in samples.iter().step_by(17) {
        assert!((g.eval(z) - v).abs() < 2e-3, "z={z}");
    }
    let dir = std::env::temp_dir().join(format!("gilo-bc-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("g.csv");
    std::fs::write(&bad, "z,value\n0.1,abc\n").unwrap();
    let err = gilo_poisson::boundary::read_boundary(&bad, &whole).unwrap_err().to_string();
    assert!(err.contains("g.csv") && err.contains("line 2"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
