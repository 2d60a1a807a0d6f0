//! Walk on Spheres against the disk's closed form, within Monte Carlo error; normalisation,
//! determinism (reference files: `reference_files.rs`).

use gilo_image::Filter;
use gilo_poisson::disk::closed_form_at;
use gilo_poisson::wos::{self, WosOptions};
use gilo_poisson::{Domain, ReferenceVolume, reference};
use std::f64::consts::TAU;

/// A smooth test boundary condition with a few harmonics and a bump.
fn g(z: f64) -> f64 {
    0.3 + (TAU * z).cos() + 0.5 * (2.0 * TAU * z).sin() + (-(z - 0.6f64).powi(2) / 0.005).exp()
}

/// `max |g'(z)| ≤ 2π + 2π + √(2/0.005)·e^{−½}` (harmonics plus the bump).
const G1: f64 = 2.0 * TAU + 12.2;
/// `max |g''(z)| ≤ (2π)² + ½(4π)² + 2/0.005`.
const G2: f64 = 39.5 + 79.0 + 400.0;
/// ε-shell used by the accuracy tests (small, so the O(ε) bias is far below the MC error).
const EPS: f64 = 1e-4;

/// Allowance for the ε-shell bias: the exit point moves by at most about `2ε` of arc length,
/// and `dz = ds/2π` on the unit circle.
fn shell_bias() -> f64 {
    2.0 * EPS * G1 / TAU
}

#[test]
fn wos_solve_matches_the_disk_closed_form() {
    let disk = Domain::builtin("disk").unwrap();
    let (w, h, n) = (8, 8, 20_000);
    let opts = WosOptions { epsilon: EPS, ..WosOptions::for_domain(&disk) };
    let sol = wos::solve_with(&disk, &g, w, h, n, 11, &opts).unwrap();
    let grid = disk.grid(w, h).unwrap();
    let (mut worst, mut checked) = (0.0f64, 0);
    for p in 0..grid.pixels() {
        let c = grid.centre_of(p);
        if !disk.contains(c) {
            assert_eq!(sol.image.data[p], 0.0);
            continue;
        }
        let exact = closed_form_at(&g, c);
        let err = (f64::from(sol.image.data[p]) - exact).abs();
        let se = f64::from(sol.std_error.data[p]);
        // 4σ of the mean, plus the ε-shell bias (exit within ε of the walk's last point).
        assert!(
            err <= 4.0 * se + shell_bias(),
            "pixel {p} at {c:?}: |{} − {exact}| = {err}, σ = {se}",
            sol.image.data[p]
        );
        worst = worst.max(err / se);
        checked += 1;
    }
    assert_eq!(sol.stats.counts.capped, 0);
    eprintln!(
        "disk solve: {checked} pixels, worst |err|/σ = {worst:.2}, {:.1} steps/walk",
        sol.stats.counts.steps_per_walk()
    );
    assert!(checked > 40);
}

/// The closed form averaged over pixel `p`'s box ∩ disk, by the midpoint rule on a 32×32 sub-grid.
fn pixel_average(disk: &Domain, grid: &gilo_image::Frame, p: usize) -> f64 {
    let ([cx, cy], [hx, hy], n) = (grid.centre_of(p), grid.pixel_size(), 32);
    let (mut sum, mut count) = (0.0, 0);
    for a in 0..n {
        for b in 0..n {
            let q = [cx + hx * ((a as f64 + 0.5) / n as f64 - 0.5), cy + hy * ((b as f64 + 0.5) / n as f64 - 0.5)];
            if disk.contains(q) {
                sum += closed_form_at(&g, q);
                count += 1;
            }
        }
    }
    sum / f64::from(count)
}

#[test]
fn pixel_footprint_walks_give_pixel_averages() {
    let disk = Domain::builtin("disk").unwrap();
    let (w, h, n) = (8, 8, 20_000);
    let opts = WosOptions { epsilon: EPS, ..WosOptions::for_domain(&disk) }.with_footprint(Filter::Pixel);
    let sol = wos::solve_with(&disk, &g, w, h, n, 12, &opts).unwrap();
    let grid = disk.grid(w, h).unwrap();
    let (mut worst, mut off_centre) = (0.0f64, 0.0f64);
    for p in (0..grid.pixels()).filter(|&p| disk.contains(grid.centre_of(p))) {
        let (u, se) = (f64::from(sol.image.data[p]), f64::from(sol.std_error.data[p]));
        let average = pixel_average(&disk, &grid, p);
        // 4σ, the ε-shell bias, and the sub-grid quadrature of the average.
        assert!((u - average).abs() <= 4.0 * se + shell_bias() + 2e-3, "pixel {p}: {u} vs average {average}, σ {se}");
        worst = worst.max((u - average).abs() / se);
        off_centre = off_centre.max((closed_form_at(&g, grid.centre_of(p)) - average).abs() / se);
    }
    eprintln!("pixel footprint: worst |err|/σ = {worst:.2}; the centre values miss by up to {off_centre:.0}σ");
    assert!(off_centre > 10.0, "the test cannot tell averages from centre values");
}

#[test]
fn harmonic_measure_integrates_to_the_closed_form_and_to_one() {
    let disk = Domain::builtin("disk").unwrap();
    let (w, h, bins, n) = (12, 12, 64, 6000);
    let opts = WosOptions { epsilon: EPS, ..WosOptions::for_domain(&disk) };
    let r = reference::harmonic_measure_with(&disk, w, h, bins, n, 5, &opts).unwrap();
    assert_eq!((r.slices.len(), r.z_bins, r.walks), (bins, bins, n));
    assert_eq!(r.z_spans, [gilo_poisson::domain::ZSpan::WHOLE_CLOSED]);
    let u = r.integrate(&g);
    let grid = r.grid().unwrap();
    let mut worst = 0.0f64;
    for p in 0..grid.pixels() {
        let col = r.column(p);
        if r.mask[p] == 0.0 {
            assert!(col.iter().all(|&v| v == 0.0) && u.data[p] == 0.0);
            continue;
        }
        let mass: f64 = col.iter().map(|v| v * r.dz()).sum();
        assert!((mass - 1.0).abs() < 1e-5, "pixel {p}: Σ P Δz = {mass}");
        // Per-pixel MC standard error of Σ_b n_b g(z_b)/N from the histogram itself.
        let gb: Vec<f64> = (0..bins).map(|b| g(r.z_of(b))).collect();
        let mean: f64 = col.iter().zip(&gb).map(|(p, g)| p * r.dz() * g).sum();
        let second: f64 = col.iter().zip(&gb).map(|(p, g)| p * r.dz() * g * g).sum();
        let se = ((second - mean * mean).max(0.0) / f64::from(n - 1)).sqrt();
        let exact = closed_form_at(&g, grid.centre_of(p));
        let err = (f64::from(u.data[p]) - exact).abs();
        // MC error, ε-shell bias, and the midpoint rule over bins of width 1/64.
        let bin_err = G2 * r.dz() * r.dz() / 24.0;
        assert!(err <= 4.0 * se + shell_bias() + bin_err, "pixel {p}: err {err}, σ {se}");
        worst = worst.max(err / se);
    }
    eprintln!("disk harmonic measure: worst |err|/σ = {worst:.2}");
}

fn bits(r: &ReferenceVolume) -> Vec<u32> {
    r.slices.iter().flat_map(|s| s.data.iter().map(|v| v.to_bits())).collect()
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let star = Domain::builtin("star").unwrap();
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let r = reference::harmonic_measure(&star, 10, 9, 16, 50, 99).unwrap();
            let s = wos::solve(&star, &g, 10, 9, 50, 99).unwrap();
            (
                bits(&r),
                s.image.data.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                r.counts.steps,
                s.stats.counts.steps,
            )
        })
    };
    let one = run(1);
    assert_eq!(one, run(3));
    let other_seed = reference::harmonic_measure(&star, 10, 9, 16, 50, 100).unwrap();
    assert_ne!(one.0, bits(&other_seed));
    // Both entry points run the same walks for the same seed, so their step counts agree.
    assert_eq!(one.2, one.3);
}

#[test]
fn step_cap_is_counted_and_still_normalised() {
    let sq = Domain::builtin("square").unwrap();
    let opts = WosOptions { epsilon: 1e-9, max_steps: 3, ..WosOptions::for_domain(&sq) };
    let r = reference::harmonic_measure_with(&sq, 6, 6, 8, 40, 1, &opts).unwrap();
    assert!(r.counts.capped > 0 && r.counts.capped <= r.counts.walks);
    let mass: f64 = r.column(14).iter().map(|v| v * r.dz()).sum();
    assert!((mass - 1.0).abs() < 1e-6);
    assert!(reference::harmonic_measure_with(&sq, 6, 6, 8, 40, 1, &WosOptions { epsilon: 0.0, ..opts }).is_err());
    assert!(reference::harmonic_measure(&sq, 6, 6, 0, 40, 1).is_err());
    assert!(wos::solve(&sq, &g, 6, 6, 0, 1).is_err());
    assert!(wos::solve(&sq, &|_| f64::NAN, 6, 6, 2, 1).is_err());
}

#[test]
fn open_curves_and_holes_absorb_walks() {
    // On the slit domain, g = 1 on the slit (its z range) and 0 elsewhere: u is the harmonic
    // measure of the slit, positive near it and below 1.
    let d = Domain::builtin("open-curve").unwrap();
    let lo = 8.0 / d.total_length();
    let sol = wos::solve(&d, &move |z| if z >= lo { 1.0 } else { 0.0 }, 16, 16, 400, 2).unwrap();
    let grid = d.grid(16, 16).unwrap();
    let near = grid.centre_of(8 * 16 + 8); // (0.0625, 0.0625): just above the slit
    assert!(near[1] > -0.1);
    let v = sol.image.data[8 * 16 + 8];
    assert!(v > 0.5 && v < 1.0, "{v}");
    assert!(sol.image.data[16 + 1] < 0.2);
}

#[test]
fn wos_reproduces_a_harmonic_polynomial_on_every_builtin() {
    // u = x² − y² + 0.5x is harmonic everywhere, so with g(z) = u(point_at(z)) on every curve
    // (holes and slits included) the solution is u itself. The exit point is the projection of
    // a point within ε, so the bias is at most ε·max|∇u| (|∇u| ≤ 2√2 + 0.5 on [−1, 1]²).
    let u = |p: [f64; 2]| p[0] * p[0] - p[1] * p[1] + 0.5 * p[0];
    for name in Domain::BUILTINS {
        let d = Domain::builtin(name).unwrap();
        let g = |z: f64| u(d.point_at(z));
        let sol = wos::solve(&d, &g, 8, 8, 4000, 17).unwrap();
        let grid = d.grid(8, 8).unwrap();
        let bias = WosOptions::for_domain(&d).epsilon * (2.0 * 2f64.sqrt() + 0.5);
        let mut worst = 0.0f64;
        for p in 0..grid.pixels() {
            if !d.contains(grid.centre_of(p)) {
                continue;
            }
            let err = (f64::from(sol.image.data[p]) - u(grid.centre_of(p))).abs();
            let se = f64::from(sol.std_error.data[p]);
            assert!(err <= 4.0 * se + bias, "{name} pixel {p}: err {err}, σ {se}");
            worst = worst.max(err / se.max(1e-12));
        }
        eprintln!("{name}: worst |err|/σ = {worst:.2}, {:.1} steps/walk", sol.stats.counts.steps_per_walk());
    }
}

/// Different values on the two faces of a slit: +1 on its upper face, −1 on its lower one and 0
/// on the square. Just above the slit u is near +1, just below near −1, and far from it near 0.
#[test]
fn each_face_of_a_slit_keeps_its_own_values() {
    let d = Domain::builtin("open-curve").unwrap();
    let slit = d.z_spans()[1];
    let mid = slit.lo + 0.5 * slit.period();
    let g = move |z: f64| {
        if z < slit.lo {
            0.0
        } else if z < mid {
            1.0
        } else {
            -1.0
        }
    };
    let size = 32;
    let sol = wos::solve(&d, &g, size, size, 400, 3).unwrap();
    let grid = d.grid(size, size).unwrap();
    let at = |p: [f64; 2]| {
        let i = ((p[0] + 1.0) / 2.0 * size as f64) as usize;
        let j = ((p[1] + 1.0) / 2.0 * size as f64) as usize;
        let k = j * size as usize + i;
        (grid.centre_of(k), sol.image.data[k])
    };
    let y = |x: f64| -0.1 + 0.3 * (std::f64::consts::PI * x / 1.2).sin();
    for x in [-0.3, 0.0, 0.3] {
        let (pa, above) = at([x, y(x) + 0.04]);
        let (pb, below) = at([x, y(x) - 0.04]);
        eprintln!("x {x}: u{pa:?} = {above:.3}, u{pb:?} = {below:.3}");
        assert!(above > 0.4 && below < -0.4, "x = {x}: above {above}, below {below}");
    }
    let (_, corner) = at([-0.95, -0.95]);
    assert!(corner.abs() < 0.1, "{corner}");
}

/// The default shell's bias where the star's arms thin to a few ε, which
/// [`WosOptions::accurate`] removes: a narrow spike on the star's lower arm (σ = 0.02 in z),
/// three solves of 8192 walks at 64² by ε, ε/10 (the accurate shell) and ε/100, compared pairwise
/// by their squared difference net of both runs' noise (their standard errors).
#[test]
fn the_accurate_shell_removes_the_default_shells_bias_on_a_narrow_spike() {
    let star = Domain::builtin("star").unwrap();
    let spike = |z: f64| {
        let d = (z - 0.7 + 0.5).rem_euclid(1.0) - 0.5;
        4.0 * (-0.5 * d * d / 0.02f64.powi(2)).exp()
    };
    let (w, h, walks) = (64u32, 64u32, 8192u32);
    let accurate = WosOptions::accurate(&star);
    let solve = |epsilon: f64, seed: u64| {
        wos::solve_with(&star, &spike, w, h, walks, seed, &WosOptions { epsilon, ..accurate }).unwrap()
    };
    let (default, tenth, hundredth) = (
        solve(WosOptions::for_domain(&star).epsilon, 31),
        solve(accurate.epsilon, 32),
        solve(0.1 * accurate.epsilon, 33),
    );
    let net_difference = |a: &wos::WosSolution, b: &wos::WosSolution| {
        let (mut diff2, mut noise2, mut norm2) = (0.0, 0.0, 0.0);
        for k in 0..a.image.data.len() {
            diff2 += f64::from(a.image.data[k] - b.image.data[k]).powi(2);
            noise2 += f64::from(a.std_error.data[k]).powi(2) + f64::from(b.std_error.data[k]).powi(2);
            norm2 += f64::from(b.image.data[k]).powi(2);
        }
        (diff2 - noise2).max(0.0).sqrt() / norm2.sqrt()
    };
    let (biased, converged) = (net_difference(&default, &tenth), net_difference(&tenth, &hundredth));
    println!("net rel L2: ε against ε/10 {biased:.4}, ε/10 against ε/100 {converged:.4}");
    assert!(biased > 0.006, "the default shell's bias shows: {biased}");
    assert!(converged < 0.5 * biased, "the accurate shell has converged: {converged} against {biased}");
}

/// One run for several boundary functions gives each the solution of its own run with the
/// same seed, mean and standard error to the bit, and the statistics of one run; on a lattice of
/// pixels it gives those pixels the same bits.
#[test]
fn many_boundary_functions_share_one_run_bit_for_bit() {
    let d = Domain::builtin("occluder").unwrap();
    let opts = WosOptions::accurate(&d);
    let bump = |z: f64| (-(z - 0.3f64).powi(2) / 0.001).exp();
    let step = |z: f64| if z < 0.5 { 1.0 } else { -2.0 };
    let functions: [&(dyn Fn(f64) -> f64 + Sync); 3] = [&g, &bump, &step];
    let many = wos::solve_many_with(&d, &functions, 12, 10, 64, 5, &opts).unwrap();
    assert_eq!(many.len(), 3);
    for (f, shared) in functions.iter().zip(&many) {
        let own = wos::solve_with(&d, f, 12, 10, 64, 5, &opts).unwrap();
        assert_eq!(shared.image.data, own.image.data);
        assert_eq!(shared.std_error.data, own.std_error.data);
        assert_eq!(shared.stats.counts, own.stats.counts);
        assert!(own.image.data.iter().any(|v| *v != 0.0));
    }
    assert_ne!(many[0].image.data, many[1].image.data);
    // On every third pixel only: those pixels as in the whole run, to the bit, the others 0.
    let third = gilo_core::io::Shard::new(0, 3).unwrap();
    let lattice = wos::solve_many_on(&d, &functions, 12, 10, third, 64, 5, &opts).unwrap();
    for (part, whole) in lattice.iter().zip(&many) {
        for p in 0..whole.image.data.len() {
            let (v, e) = if p % 3 == 0 { (whole.image.data[p], whole.std_error.data[p]) } else { (0.0, 0.0) };
            assert_eq!((part.image.data[p], part.std_error.data[p]), (v, e), "pixel {p}");
        }
    }
    assert!(lattice[0].stats.counts.walks < many[0].stats.counts.walks / 2);
    let nan = |_: f64| f64::NAN;
    let with_nan: [&(dyn Fn(f64) -> f64 + Sync); 2] = [&g, &nan];
    let err = wos::solve_many_with(&d, &with_nan, 4, 4, 4, 5, &opts).unwrap_err();
    assert!(err.to_string().contains("non-finite"), "{err}");
}
