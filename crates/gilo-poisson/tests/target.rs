//! The kernel fit to an error target on unseen boundary values (`gilo_poisson::target`), on a
//! tiny, noisy disk reference: a loose target is met in round 1; a middling one needs further
//! rounds, each continuing from the last kernel, and is met there; a target no kernel of this
//! reference can resolve stops at the noise floor and still gives the best kernel it saw. The
//! rounds give the same bits on any number of threads.

use gilo_fit::fit::{Budget, Fitter};
use gilo_poisson::kernel::{fit_config, kernel_slicer};
use gilo_poisson::target::{Stop, TargetFit, UnseenTarget, fit_to_unseen_target, slice_target, unseen_rel_l2};
use gilo_poisson::{Domain, ReferenceVolume};
use gilo_raster::render::Backend;
use std::sync::atomic::AtomicBool;

fn fit(domain: &Domain, reference: &ReferenceVolume, target: f64) -> TargetFit {
    let slicer = kernel_slicer(domain, reference).unwrap();
    let budget = Budget::TargetRelL2 { rel_l2: slice_target(target, reference.noise_rel_l2()), max_lobes: 400 };
    let first = Fitter::new(&slicer, fit_config(budget, 400, 1, reference.z_bins), Backend::Cpu).unwrap();
    let target = UnseenTarget { rel_l2: target, max_rounds: 4 };
    let stop = AtomicBool::new(false);
    fit_to_unseen_target(first, &slicer, domain, reference, &target, &mut |_, f| {
        f.run(None, &stop, &mut |_| {}).map(|_| ())
    })
    .unwrap()
}

/// The kept kernel is the round with the lowest unseen error, and its error is what it reads.
fn check_best(domain: &Domain, reference: &ReferenceVolume, t: &TargetFit) {
    let lowest = t.rounds.iter().map(|r| r.unseen_rel_l2).fold(f64::INFINITY, f64::min);
    assert_eq!(t.unseen_rel_l2, lowest);
    assert_eq!(t.rounds[t.best_round].unseen_rel_l2, lowest);
    assert_eq!(t.kernel.len(), t.rounds[t.best_round].lobes);
    let again = unseen_rel_l2(&t.kernel, domain, reference.width, Backend::Cpu).unwrap();
    assert!((again - lowest).abs() < 1e-12, "{again} vs {lowest}");
    assert_eq!(t.kernel.meta["target_fit"]["target_met"], t.stop.met());
}

#[test]
fn rounds_stop_at_the_target_or_at_the_noise_floor() {
    let domain = Domain::builtin("disk").unwrap();
    let reference = gilo_poisson::reference::harmonic_measure(&domain, 20, 20, 16, 300, 1).unwrap();
    let noise = reference.noise_rel_l2();
    assert!(noise > 0.05 && noise < 0.3, "{noise}");

    let loose = fit(&domain, &reference, 0.5);
    println!("loose: {:?} {:?}", loose.stop, loose.rounds);
    assert_eq!((loose.stop, loose.rounds.len()), (Stop::Met, 1));
    assert!(loose.unseen_rel_l2 <= 0.5);
    check_best(&domain, &reference, &loose);

    // Round 1 ends at its iteration cap with an unseen error of about 0.28; the rounds after it
    // continue from its kernel and bring the unseen error down to the target.
    let middling = fit(&domain, &reference, 0.15);
    println!("middling: {:?} {:?}", middling.stop, middling.rounds);
    assert_eq!(middling.stop, Stop::Met);
    assert!(middling.rounds.len() >= 2 && middling.unseen_rel_l2 <= 0.15);
    assert!(middling.rounds[0].unseen_rel_l2 > 0.15, "round 1 alone must miss it: {:?}", middling.rounds[0]);
    check_best(&domain, &reference, &middling);
    // Seeded rounds: the same kernel and rounds on one thread as on the default pool.
    let one_thread = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let again = one_thread.install(|| fit(&domain, &reference, 0.15));
    assert_eq!(again.kernel, middling.kernel);
    let lobes = |t: &TargetFit| t.rounds.iter().map(|r| (r.lobes, r.iterations, r.unseen_rel_l2)).collect::<Vec<_>>();
    assert_eq!(lobes(&again), lobes(&middling));

    // E far below the noise: the kernel's error cannot be resolved that finely.
    let impossible = fit(&domain, &reference, 1e-3);
    println!("impossible: {:?} {:?}", impossible.stop, impossible.rounds);
    let Stop::NoiseFloor { kernel_error, noise: floor } = impossible.stop else {
        panic!("stopped for another reason: {}", impossible.stop);
    };
    assert!(kernel_error < floor && floor == noise, "{kernel_error} {floor}");
    assert!(impossible.stop.to_string().contains("noise floor"));
    assert!(!impossible.stop.met() && impossible.unseen_rel_l2 > 1e-3);
    check_best(&domain, &reference, &impossible);
    // Every round past the first aimed at a kernel error above the noise.
    for r in &impossible.rounds[1..] {
        assert!(r.slice_target >= slice_target(noise, noise), "{r:?}");
    }
}
