//! Boundaries of several curves: each curve's span of z is its own (closed curves periodic within
//! their span, nothing joining two spans) in the boundary values, the kernel fit and the solve.

use gilo_fit::fit::Budget;
use gilo_image::Filter;
use gilo_poisson::boundary::{SpanValues, read_boundary};
use gilo_poisson::domain::ZSpan;
use gilo_poisson::harmonic::{self, Harmonic};
use gilo_poisson::kernel::{fit_config, fit_kernel};
use gilo_poisson::solve::{SolveSettings, Solver};
use gilo_poisson::{Curve, Domain, WosOptions, wos};
use gilo_raster::render::Backend;
use std::f64::consts::TAU;
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

/// A closed regular `n`-gon of radius `r` about `c`, counter-clockwise from `+x`.
fn circle(c: [f64; 2], r: f64, n: usize) -> Curve {
    let points = (0..n).map(|k| (TAU * k as f64 / n as f64).sin_cos()).map(|(s, co)| [c[0] + r * co, c[1] + r * s]);
    Curve { points: points.collect(), closed: true }
}

/// The unit disk with an off-centre circular hole of radius 0.3: two closed curves.
fn holed_disk() -> Domain {
    Domain::new(vec![circle([0.0, 0.0], 1.0, 256), circle([0.25, 0.1], 0.3, 96)]).unwrap()
}

/// A CSV of `n` samples `z, f(point_at(z))` at `z = (k + ½)/n`, in a fresh temporary file.
fn csv(domain: &Domain, name: &str, n: usize, f: impl Fn([f64; 2]) -> f64) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("gilo-spans-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("g.csv");
    let rows: String = (0..n)
        .map(|k| {
            let z = (k as f64 + 0.5) / n as f64;
            format!("{z},{}\n", f(domain.point_at(z)))
        })
        .collect();
    std::fs::write(&path, format!("z,value\n{rows}")).unwrap();
    path
}

#[test]
fn spans_follow_the_curves_in_file_order() {
    let d = holed_disk();
    let spans = d.z_spans();
    let l1 = d.curves()[0].points.len() as f64 * 2.0 * (TAU / 512.0).sin();
    let split = l1 / d.total_length();
    assert_eq!(spans.len(), 2);
    assert_eq!((spans[0].lo, spans[1].hi), (0.0, 1.0));
    assert!((spans[0].hi - split).abs() < 1e-12 && spans[1].lo == spans[0].hi);
    assert!(spans.iter().all(|s| s.closed));
    assert_eq!(Domain::builtin("disk").unwrap().z_spans(), [ZSpan::WHOLE_CLOSED]);
    // A slit is walked around, both faces: a periodic span twice its length.
    let d = Domain::builtin("open-curve").unwrap();
    let slit = d.z_spans();
    assert!(slit.iter().all(|s| s.closed));
    let slit_length: f64 = d.curves()[1].points.windows(2).map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1])).sum();
    assert!((slit[1].period() - 2.0 * slit_length / d.total_length()).abs() < 1e-12);
}

/// A constant read from a CSV stays that constant up to each span's ends: nothing joins the
/// hole's end (z → 1) to the outer curve's start (z = 0), nor the two sides of the junction.
#[test]
fn a_constant_from_csv_is_constant_up_to_every_span_end() {
    let d = holed_disk();
    let spans = d.z_spans();
    let path = csv(&d, "constant", 400, |_| 1.0);
    let g = SpanValues::new(&read_boundary(&path, &spans).unwrap(), &spans).unwrap();
    let j = spans[0].hi;
    for z in [0.0, 5e-4, 0.5, j - 5e-4, j - 1e-9, j, j + 5e-4, 0.9995, 1.0 - 1e-9] {
        assert!((g.eval(z) - 1.0).abs() < 1e-6, "z = {z}: {}", g.eval(z));
    }
    let _ = std::fs::remove_dir_all(path.parent().unwrap());
}

/// A kernel fitted on the holed disk (32² reference of 48 bins × 1500 walks, 400 lobes, 1000
/// iterations; about 15 s), solved at 32² from 1024-sample boundary values: the harmonic measure
/// (g ≡ 1, the kernel unnormalised) is 1 within a few percent two reference pixels in from the
/// boundary, and harmonic functions (normalised solves) match their exact values about as well as
/// Walk on Spheres with 256 walks on the same fitted g. Measured values are printed; the bounds sit above them with some margin.
#[test]
fn holed_disk_kernel_solves_constant_and_harmonic_boundary_values() {
    let d = holed_disk();
    let spans = d.z_spans();
    let (res, size) = (32, 32);
    let opts = WosOptions::for_domain(&d).with_footprint(Filter::Pixel);
    let reference = gilo_poisson::reference::harmonic_measure_with(&d, res, res, 48, 1500, 1, &opts).unwrap();
    let config = fit_config(Budget::Lobes(400), 1000, 1, reference.z_bins);
    let (kernel, eval) =
        fit_kernel(&d, &reference, config, Backend::Cpu, &AtomicBool::new(false), &mut |_| {}).unwrap();
    let two_pixels = 2.0 * 2.0 / res as f64;
    let mask = d.interior(&d.grid(size, size).unwrap());
    for f in Harmonic::ALL {
        // The unit response is checked unnormalised (normalised it is 1 by construction).
        let settings = SolveSettings { normalise: f != Harmonic::One, ..SolveSettings::exact(Backend::Cpu) };
        let solver = Solver::new(&kernel, &d, (size, size), &settings).unwrap();
        let c = harmonic::check(&solver, f, 1024, two_pixels).unwrap();
        let g = f.boundary_values(&d, 1024).unwrap();
        let values = SpanValues::new(&g, &spans).unwrap();
        let mc = wos::solve(&d, &|z| values.eval(z), size, size, 256, 7).unwrap();
        let exact = f.exact_image(&d, size, size).unwrap();
        let wos_err = harmonic::pixel_errors(&mc.image, &exact, &mask).unwrap();
        println!(
            "{}: kernel rel L2 {:.4}, worst {:.4} ({:.4} two pixels in), rim bias {:+.4}; WoS 256 walks rel L2 {:.4}, \
             worst {:.4} (fit rel L2 {:.3})",
            f.name(),
            c.all.rel_l2,
            c.all.worst,
            c.inset.worst,
            c.rim_bias,
            wos_err.rel_l2,
            wos_err.worst,
            eval.rel_l2
        );
        assert!(c.all.rel_l2 < 0.08 && c.all.worst < 0.3, "{}: {:?}", f.name(), c.all);
        assert!(c.inset.worst < 0.1, "{}: worst {} two pixels in", f.name(), c.inset.worst);
        // WoS is exact for g ≡ 1 (every walk ends on the boundary), so only the others compare.
        if f != Harmonic::One {
            assert!(
                c.all.rel_l2 < 1.5 * wos_err.rel_l2 + 0.01,
                "{}: {} against WoS {}",
                f.name(),
                c.all.rel_l2,
                wos_err.rel_l2
            );
        }
    }
}

/// A kernel whose recorded z spans differ from its domain's (one fitted when a slit had a single
/// face) is refused with a message to refit, rather than solved with the wrong values.
#[test]
fn a_kernel_of_another_z_convention_is_refused() {
    let d = Domain::builtin("open-curve").unwrap();
    let mut kernel = gilo_core::Mixture::new_kernel(3, 2, 1).unwrap();
    kernel.push(&[1.0], &[0.0, 0.0, 0.5], &[0.1, 0.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 0.01]).unwrap();
    kernel.meta.insert("domain".into(), serde_json::Value::String(d.to_json()));
    kernel.meta.insert("z_spans".into(), serde_json::to_value(d.z_spans()).unwrap());
    assert!(gilo_poisson::kernel::kernel_domain(&kernel).is_ok());
    let one_faced = [ZSpan { lo: 0.0, hi: 0.775, closed: true }, ZSpan { lo: 0.775, hi: 1.0, closed: false }];
    kernel.meta.insert("z_spans".into(), serde_json::to_value(one_faced).unwrap());
    let err = gilo_poisson::kernel::kernel_domain(&kernel).unwrap_err().to_string();
    assert!(err.contains("refit"), "{err}");
}

/// The binned reader of boundary values agrees with the full sum on every span: two closed
/// curves and a slit, lobes of σ from 0.002 to 0.2, some across a span's ends and its wrap.
#[test]
fn binned_boundary_values_agree_with_the_full_sum() {
    let mut curves = holed_disk().curves().to_vec();
    curves.push(Curve { points: vec![[-0.7, -0.2], [-0.4, -0.5]], closed: false });
    let domain = Domain::new(curves).unwrap();
    let spans = domain.z_spans();
    assert_eq!(spans.len(), 3);
    let mut g = gilo_core::Mixture::new(1, 1).unwrap();
    for (k, span) in spans.iter().enumerate() {
        for (j, (at, sigma)) in [(0.0, 0.002), (0.3, 0.02), (0.98, 0.05), (0.5, 0.2)].into_iter().enumerate() {
            let w = if (k + j) % 2 == 0 { 1.0 } else { -0.4 };
            g.push(&[w], &[span.lo + at * span.period()], &[sigma * sigma]).unwrap();
        }
    }
    let full = SpanValues::new(&g, &spans).unwrap();
    let binned = full.binned();
    let n = 20_000;
    let (mut worst, mut peak) = (0.0f64, 0.0f64);
    for k in 0..n {
        let z = (k as f64 + 0.37) / n as f64;
        let (a, b) = (full.eval(z), binned.eval(z));
        worst = worst.max((a - b).abs());
        peak = peak.max(a.abs());
    }
    println!("binned values: worst difference {worst:.2e} of a peak {peak:.2}");
    assert!(peak > 100.0 && worst <= 1e-6 * peak, "{worst} of {peak}");
}

/// A hole shorter than one z bin: an explicit bin count that leaves its span no bin centre is
/// refused, naming the curve; the default count gives it bins, and the interior pixel next to
/// the hole (a pixel centre sits in it) sees its harmonic measure there (with 128 bins its exits would have been dropped).
#[test]
fn a_hole_shorter_than_a_bin_gets_bins_of_its_own() {
    let square = Curve { points: vec![[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]], closed: true };
    let hole_centre = [0.3125, 0.1875];
    let d = Domain::new(vec![square, circle(hole_centre, 5e-4, 12)]).unwrap();
    let spans = d.z_spans();
    let centres_on =
        |b: usize, s: &ZSpan| (0..b).filter(|k| (s.lo..s.hi).contains(&((*k as f64 + 0.5) / b as f64))).count();
    let mut refused = 0;
    for b in [128, 256, 512, 1024] {
        let bins = gilo_poisson::reference::SpanBins::new(&spans, b);
        if centres_on(b, &spans[1]) == 0 {
            let err = bins.unwrap_err().to_string();
            assert!(err.contains("curve 1") && err.contains("z bins"), "{err}");
            refused += 1;
        } else {
            assert!(bins.is_ok(), "{b} bins");
        }
    }
    assert!(refused > 0, "the hole is shorter than the bins tried");

    let (res, walks) = (16u32, 400u32);
    let b = gilo_poisson::reference::default_z_bins(&d, res, res).unwrap();
    assert!(centres_on(b, &spans[1]) >= 2, "{b} default bins");
    let volume = gilo_poisson::reference::harmonic_measure(&d, res, res, b, walks, 3).unwrap();
    let grid = volume.grid().unwrap();
    let nearest = (0..grid.pixels())
        .filter(|&p| volume.mask[p] != 0.0)
        .min_by(|&p, &q| {
            let dist = |p: usize| {
                let c = grid.centre_of(p);
                (c[0] - hole_centre[0]).hypot(c[1] - hole_centre[1])
            };
            dist(p).total_cmp(&dist(q))
        })
        .unwrap();
    let on_hole: f64 = (0..b)
        .filter(|&k| (spans[1].lo..spans[1].hi).contains(&volume.z_of(k)))
        .map(|k| f64::from(volume.density(nearest, k)) * volume.dz())
        .sum();
    let total: f64 = volume.column(nearest).iter().sum::<f64>() * volume.dz();
    println!("{b} bins; the pixel by the hole sends {on_hole:.3} of its walks there (total {total:.3})");
    // Σ P_b Δz is 1 but for the bin straddling the two spans' meeting point: its sliver of the
    // other span is left out, and its density is over its width on its own span (SpanBins).
    assert!(on_hole > 0.05 && (total - 1.0).abs() < 0.05, "hole {on_hole}, total {total}");
}
