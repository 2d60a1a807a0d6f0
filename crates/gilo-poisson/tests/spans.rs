//! Boundaries of several curves: each curve's span of z is its own (closed curves periodic within
//! their span, nothing joining two spans) in the boundary values, the kernel fit and the solve.

use gilo_core::{CullPolicy, Mixture};
use gilo_fit::fit::Budget;
use gilo_image::Filter;
use gilo_image::Image;
use gilo_poisson::boundary::{SpanValues, read_boundary};
use gilo_poisson::domain::ZSpan;
use gilo_poisson::kernel::{fit_config, fit_kernel};
use gilo_poisson::solve::solve;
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

/// `(worst |u − exact|, relative L2, worst |u − exact| beyond `inset` of the boundary)` over the
/// interior pixels of a `size²` grid.
fn errors(domain: &Domain, u: &Image, size: u32, inset: f64, exact: impl Fn([f64; 2]) -> f64) -> (f64, f64, f64) {
    let grid = domain.grid(size, size).unwrap();
    let inside = domain.interior(&grid);
    let (mut worst, mut worst_inset, mut err2, mut ref2) = (0.0f64, 0.0f64, 0.0, 0.0);
    for p in (0..grid.pixels()).filter(|&p| inside[p]) {
        let c = grid.centre_of(p);
        let (v, e) = (f64::from(u.data[p]), exact(c));
        worst = worst.max((v - e).abs());
        if domain.closest(c).0 > inset {
            worst_inset = worst_inset.max((v - e).abs());
        }
        err2 += (v - e).powi(2);
        ref2 += e * e;
    }
    (worst, (err2 / ref2).sqrt(), worst_inset)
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
    let slit = Domain::builtin("open-curve").unwrap().z_spans();
    assert!(slit[0].closed && !slit[1].closed);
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

/// A test case: name, exact solution (and boundary values), bound on the worst pixel, bound on
/// the relative L2.
type Case = (&'static str, fn([f64; 2]) -> f64, f64, f64);

/// A kernel fitted on the holed disk (32² reference of 48 bins × 1500 walks, 400 lobes, 1000
/// iterations; about 15 s), solved at 32² from 2000-sample CSVs: the harmonic measure (g ≡ 1) is
/// 1 within 6% two reference pixels in from the boundary and within 25% at the rim pixels, and
/// harmonic functions match their exact values (rel L2 ≤ 8%) about as well as Walk on Spheres
/// with 256 walks on the same fitted g. Measured: g ≡ 1 rel L2 0.030, worst 0.16 (0.046 two
/// pixels in); x² − y² 0.040 (WoS 0.060); Re z³ 0.051 (WoS 0.077); e^{2x} cos 2y 0.043 (WoS
/// 0.035). With one period-1 basis for g and no spans (before) the harmonic functions read 0.35–0.55.
#[test]
fn holed_disk_kernel_solves_constant_and_harmonic_boundary_values() {
    let d = holed_disk();
    let spans = d.z_spans();
    let (res, size) = (32, 32);
    let opts = WosOptions::for_domain(&d).with_footprint(Filter::Pixel);
    let reference = gilo_poisson::reference::harmonic_measure_with(&d, res, res, 48, 1500, 1, &opts).unwrap();
    let config = fit_config(Budget::Lobes(400), 1000, 1);
    let (kernel, eval) =
        fit_kernel(&d, &reference, config, Backend::Cpu, &AtomicBool::new(false), &mut |_| {}).unwrap();
    let two_pixels = 2.0 * 2.0 / res as f64;
    let cases: [Case; 4] = [
        ("g = 1", |_| 1.0, 0.25, 0.05),
        ("x² − y²", |p| p[0] * p[0] - p[1] * p[1], 0.3, 0.08),
        ("Re z³", |p| p[0].powi(3) - 3.0 * p[0] * p[1] * p[1], 0.3, 0.08),
        ("e^2x cos 2y", |p| (2.0 * p[0]).exp() * (2.0 * p[1]).cos(), 1.5, 0.08),
    ];
    for (name, f, worst_bound, l2_bound) in cases {
        let path = csv(&d, &name.replace(|c: char| !c.is_ascii_alphanumeric(), ""), 2000, f);
        let g: Mixture = read_boundary(&path, &spans).unwrap();
        let s = solve(&kernel, &g, &d, (size, size), &CullPolicy::NONE, Backend::Cpu).unwrap();
        let (worst, l2, inset) = errors(&d, &s.image, size, two_pixels, f);
        let values = SpanValues::new(&g, &spans).unwrap();
        let mc = wos::solve(&d, &|z| values.eval(z), size, size, 256, 7).unwrap();
        let (mc_worst, mc_l2, _) = errors(&d, &mc.image, size, two_pixels, f);
        println!(
            "{name}: kernel worst {worst:.4} ({inset:.4} two pixels in), rel L2 {l2:.4}; \
             WoS 256 walks worst {mc_worst:.4}, rel L2 {mc_l2:.4} (fit rel L2 {:.3})",
            eval.rel_l2
        );
        assert!(worst < worst_bound && l2 < l2_bound, "{name}: worst {worst}, rel L2 {l2}");
        if name == "g = 1" {
            assert!(inset < 0.06, "g = 1: |u − 1| = {inset} two pixels in");
        } else {
            assert!(l2 < 1.5 * mc_l2 + 0.01, "{name}: rel L2 {l2} against WoS {mc_l2}");
        }
        let _ = std::fs::remove_dir_all(path.parent().unwrap());
    }
}
