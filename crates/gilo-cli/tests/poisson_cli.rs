//! `gilo poisson ...` end to end: reference → fit (budget and rel-L2 target) → solve (JSON and
//! CSV boundaries) → WoS → inverse; bad input naming the file; the shipped disk kernel meeting
//! the ≤ 2% target on unseen boundary values; and `gilo poisson demo` writing its report.

use gilo_poisson::boundary::{SpanValues, held_out_cases, narrow_spike_cases, spike_cases};
use gilo_poisson::harmonic::{self, Harmonic};
use gilo_poisson::solve::{SolveSettings, Solver, solve};
use gilo_poisson::{Domain, disk};
use gilo_raster::render::Backend;
use std::path::Path;

mod common;
use common::{dir, gilo, json};

fn path(d: &Path, name: &str) -> String {
    d.join(name).display().to_string()
}

const BOUNDARY: &str = r#"{"dim": 1, "gaussians": [{"weight": 0.3, "mean": [0.25], "cov": [[0.004]]}]}"#;

/// Runs `gilo` with the space-separated `fixed` words followed by `extra` (paths), and parses
/// its JSON summary.
fn run(fixed: &str, extra: &[&str]) -> serde_json::Value {
    let args: Vec<&str> = fixed.split_whitespace().chain(extra.iter().copied()).collect();
    json(&gilo(&args))
}

#[test]
fn every_poisson_subcommand_runs_end_to_end() {
    let d = dir("poisson-ok");
    let (reference, kernel, grown) = (path(&d, "ref.safetensors"), path(&d, "k.json"), path(&d, "grown.safetensors"));
    let r = run("poisson reference --domain disk --res 20 --z-bins 16 --walks 300 -o", &[&reference]);
    assert!(r["walks_per_second"].as_f64().unwrap() > 0.0);
    assert_eq!(r["z_bins"], 16);
    // Without --z-bins the star's thin arms take 256 bins (gilo_poisson::reference::default_z_bins).
    let star = run("poisson reference --domain star --res 24 --walks 2 -o", &[&path(&d, "star.ref.safetensors")]);
    assert_eq!(star["z_bins"], 256);
    let f = run("poisson fit --domain disk --gaussians 40 --iters 60 --reference", &[&reference, "-o", &kernel]);
    assert_eq!(f["lobes"], 40);
    let noise = f["reference_noise_rel_l2"].as_f64().unwrap();
    assert!(noise > 0.05 && noise < 1.0, "300 walks over 16 bins are noisy: {noise}");
    assert!(f["rel_l2"].as_f64().unwrap() >= 0.5 * noise, "a fit cannot beat the reference's noise by much");
    // A relative-L2 target grows the kernel from a few lobes, within the cap.
    let g = run(
        "poisson fit --domain disk --target-rel-l2 0.6 --max-gaussians 48 --iters 400 --reference",
        &[&reference, "-o", &grown],
    );
    let lobes = g["lobes"].as_u64().unwrap();
    assert!((16..=48).contains(&lobes), "{lobes}");
    // The loose target is met on the unseen harmonic checks in round 1.
    assert_eq!((&g["target_met"], g["rounds"].as_array().unwrap().len()), (&true.into(), 1), "{g}");
    assert!(g["unseen_rel_l2"].as_f64().unwrap() <= 0.6, "{g}");
    // A target far below the reference's noise is a result, not bad input: the rounds stop at
    // the noise floor, say so, and the best kernel is written.
    let floor = path(&d, "floor.json");
    let o = gilo(&[
        "poisson",
        "fit",
        "--domain",
        "disk",
        "--target-rel-l2",
        "0.001",
        "--max-gaussians",
        "400",
        "--iters",
        "400",
        "--reference",
        &reference,
        "-o",
        &floor,
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    let h = json(&o);
    assert_eq!(h["target_met"], false, "{h}");
    assert!(h["stopped_because"].as_str().unwrap().contains("noise floor"), "{h}");
    assert!(err.contains("misses the target") && err.contains("noise floor"), "{err}");
    let written = gilo_core::io::read_mixture(Path::new(&floor)).unwrap();
    assert_eq!(written.len() as u64, h["lobes"].as_u64().unwrap());
    assert_eq!(written.meta["target_fit"]["target_met"], false);
    // Both report their error on exact harmonic solutions they never saw (a coarse, noisy
    // reference: far above 2%, but finite and below the useless level of 1).
    for fit in [&f, &g] {
        let unseen = fit["unseen_rel_l2"].as_f64().unwrap();
        assert!(unseen.is_finite() && unseen > 0.0 && unseen < 1.0, "{fit}");
    }

    let boundary = path(&d, "g.json");
    std::fs::write(&boundary, BOUNDARY).unwrap();
    let csv = path(&d, "g.csv");
    std::fs::write(
        &csv,
        (0..64).map(|k| format!("{},{}\n", k as f64 / 64.0, (k as f64 / 10.0).sin())).collect::<String>(),
    )
    .unwrap();
    // The conditional solve forms no output lobes; `auto` picks by the input's lobe count.
    let cases = [
        (&boundary, &["--method", "conditional"][..], Some("conditional")),
        (&csv, &["--method", "pairs", "--cull-mass", "1e-6"][..], Some("pairs")),
        (&csv, &["--no-boundary-layer"][..], None),
    ];
    for (b, extra, expected) in cases {
        let out = path(&d, "u.exr");
        let mut args = vec![
            "poisson",
            "solve",
            "--kernel",
            &kernel,
            "--boundary",
            b,
            "--size",
            "32x32",
            "--backend",
            "cpu",
            "-o",
            &out,
        ];
        args.extend(extra);
        let s = json(&gilo(&args));
        let method = s["method"].as_str().unwrap();
        assert!(expected.is_none_or(|m| m == method) && ["pairs", "conditional"].contains(&method), "{s}");
        assert_eq!(s["output_lobes"].as_u64().unwrap() > 0, method == "pairs", "{s}");
        assert!(Path::new(&out).exists() && d.join("u.png").exists());
        // The fitted kernel records its reference grid, so its solves have a boundary layer.
        let layer = s["boundary_layer"]["pixels"].as_u64();
        assert_eq!(layer.is_some_and(|n| n > 0), !extra.contains(&"--no-boundary-layer"), "{s}");
    }
    let wos = path(&d, "wos.exr");
    let w = run("poisson wos --domain disk --size 24x24 --walks 16 --boundary", &[&boundary, "-o", &wos]);
    assert!(w["seconds"].as_f64().unwrap() > 0.0);
    let inv = path(&d, "inv.json");
    let i = run("poisson inverse --lobes 6 --iters 30 --kernel", &[&kernel, "--target", &wos, "-o", &inv]);
    assert!(i["loss_last"].as_f64().unwrap() <= i["loss_first"].as_f64().unwrap());
    assert!(Path::new(&inv).exists());
}

#[test]
fn bad_poisson_input_names_the_file_and_exits_2() {
    let d = dir("poisson-bad");
    let missing = path(&d, "missing.safetensors");
    let out = path(&d, "k.json");
    let cases: Vec<(Vec<String>, String)> = vec![
        (
            ["poisson", "reference", "--domain", "no-such-shape", "-o", &out].map(String::from).to_vec(),
            "no-such-shape".into(),
        ),
        (
            ["poisson", "demo", "--out", &path(&d, "demo"), "--steps", "harmonic,nope"].map(String::from).to_vec(),
            "no step \"nope\"; the steps are accuracy, spikes".into(),
        ),
        (
            ["poisson", "demo", "--out", &path(&d, "demo"), "--domains", "star,moon"].map(String::from).to_vec(),
            "no demo domain \"moon\"; the domains are disk, star".into(),
        ),
        (
            ["poisson", "fit", "--domain", "disk", "--reference", &missing, "--gaussians", "4", "-o", &out]
                .map(String::from)
                .to_vec(),
            "missing.safetensors".into(),
        ),
        (
            {
                let bad = path(&d, "bad.csv");
                std::fs::write(&bad, "0.1,1\nzero,2\n").unwrap();
                let kernel = path(&d, "k0.json");
                std::fs::write(&kernel, r#"{"dim": 3, "out_dim": 2, "gaussians": []}"#).unwrap();
                ["poisson", "solve", "--kernel", &kernel, "--boundary", &bad, "-o", &path(&d, "u.exr")]
                    .map(String::from)
                    .to_vec()
            },
            "k0.json".into(),
        ),
        (
            // A hole shorter than one of the asked z bins would get no slice: refused, naming
            // the domain file.
            {
                let tiny = path(&d, "tiny-hole.json");
                let hole: Vec<String> = (0..12)
                    .map(|k| std::f64::consts::TAU * f64::from(k) / 12.0)
                    .map(|a| format!("[{}, {}]", 0.3 + 5e-4 * a.cos(), 0.2 + 5e-4 * a.sin()))
                    .collect();
                let square = "[[-1, -1], [1, -1], [1, 1], [-1, 1]]";
                let json = format!(
                    r#"{{"curves": [{{"points": {square}, "closed": true}}, {{"points": [{}], "closed": true}}]}}"#,
                    hole.join(", ")
                );
                std::fs::write(&tiny, json).unwrap();
                ["poisson", "reference", "--domain", &tiny, "--res", "8", "--z-bins", "128", "--walks", "4", "-o", &out]
                    .map(String::from)
                    .to_vec()
            },
            "tiny-hole.json".into(),
        ),
        (
            // A reference of another domain (its z spans differ) is refused before fitting.
            {
                let square = path(&d, "square.ref.safetensors");
                run("poisson reference --domain square --res 8 --z-bins 4 --walks 10 -o", &[&square]);
                ["poisson", "fit", "--domain", "open-curve", "--reference", &square, "--gaussians", "4", "-o", &out]
                    .map(String::from)
                    .to_vec()
            },
            "square.ref.safetensors".into(),
        ),
    ];
    // A target that is not a positive number, or no round at all, is refused before fitting.
    let square = path(&d, "square.ref.safetensors");
    let target_cases = [
        (["--target-rel-l2=-0.02", "--max-rounds=4"], "unseen error target"),
        (["--target-rel-l2=0.02", "--max-rounds=0"], "round cap"),
    ];
    let cases = cases.into_iter().chain(target_cases.map(|(options, needle)| {
        let fixed = ["poisson", "fit", "--domain", "square", "--reference", &square, "-o", &out];
        (fixed.iter().chain(&options).map(|s| s.to_string()).collect(), needle.to_string())
    }));
    for (args, needle) in cases {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = gilo(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(&needle), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    assert!(!Path::new(&out).exists() && !Path::new(&path(&d, "demo")).exists());
}

/// The shipped demo kernel against the closed form, on boundary values it was not fitted to: the
/// held-out cases, and narrow spikes at the four axes (where pixel centres come closest to the
/// boundary) and across the wrap, at the demo's 128² and at 256² (sampling between the
/// reference's pixels, where an unconstrained sub-pixel lobe would show).
#[test]
fn shipped_disk_kernel_meets_the_two_percent_target() {
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/poisson_disk_kernel.safetensors");
    let kernel = gilo_core::io::read_mixture(&file).unwrap();
    let domain = Domain::builtin("disk").unwrap();
    let cases = [held_out_cases().unwrap(), spike_cases().unwrap(), narrow_spike_cases().unwrap()].concat();
    for size in [128u32, 256] {
        for (name, g) in &cases {
            let values = SpanValues::new(g, &domain.z_spans()).unwrap();
            let f = |z: f64| values.eval(z);
            let exact = disk::closed_form_image(&f, size, size).unwrap();
            let s = solve(&kernel, g, &domain, (size, size), &SolveSettings::exact(Backend::Cpu)).unwrap();
            let err = disk::rel_l2_within(&s.image, &exact, 0.95).unwrap();
            println!("{size}² {name}: rel L2 {err:.4}");
            assert!(err <= 0.02, "{size}² {name}: rel L2 {err}");
        }
    }
}

/// The open curve's bounds on the slit angle over 2π (inset, interior), which jumps by 1 across
/// the slit: measured 3.2% and 3.7% with the faces cut and the boundary layer (3000 lobes; 6.0%
/// over the interior without the layer, 6.4% with 1200 lobes), where the kernel fitted uncut read
/// 3.2% and 10.4% (its error a line along the whole slit). What remains sits at the two tips,
/// where the function winds through every value.
const SLIT_ANGLE_BOUNDS: (f64, f64) = (0.036, 0.045);

/// The shipped kernels against exact harmonic solutions (no Monte Carlo noise), at 128².
///
/// Per domain: bounds beyond 0.05 of the boundary and over the whole interior for the normalised
/// solve (`u = K[g] / K[1]`, the default), each a little above what was measured, and for the
/// kernel's own unit response `K[1]` (unnormalised, f ≡ 1), which guards the fit itself.
/// Normalised, measured: disk 0.3–1.1% over the interior, occluder 0.3–1.0%, open-curve
/// 0.3–1.4% (its kernel fitted with two-faced slits, cut in the splat, its lobes kept in their
/// spans and its reference's bin across the spans' junction read per span; 1.8% before; 1.5% on
/// Re (x+iy)³ beyond the inset, guarded at 2.5%) and star 0.3–0.6% (its kernel fitted to 256 z bins at
/// 128² at 16 slices a step; 0.3–1.2% at 8, and the 128-bin one at 64² read 0.4–2.9%), all
/// within the issue's 2%. Beyond the inset the star reads 0.5–3.7%: its x² − y² is small in the
/// body, where the arms meet (7.9% at 8 slices a step), and is guarded at 4.5%. The octopus
/// (3000 lobes at 64²) reads 0.2–0.5% (1.1–1.4% beyond the inset; 1.7% with 1200 lobes), its
/// tapering arm tips bridged by the boundary layer's gaps (25–34% without the layer).
/// Unnormalised the same kernels read 1.6–2.8%, 3.3% (star), 2.5%, 3.3% and 17% (the octopus,
/// in the tips the kernel cannot resolve; 1.7% beyond the inset).
#[test]
fn shipped_kernels_against_exact_harmonic_solutions() {
    // (domain, normalised inset bound, normalised interior bound, unit-response inset, interior)
    let cases = [
        ("disk", 0.02, 0.02, 0.02, 0.04),
        ("star", 0.045, 0.02, 0.035, 0.04),
        ("occluder", 0.02, 0.02, 0.025, 0.045),
        ("open-curve", 0.025, 0.02, 0.025, 0.04),
        ("octopus", 0.02, 0.02, 0.03, 0.2),
    ];
    for (name, inset_bound, all_bound, unit_inset, unit_all) in cases {
        let file = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("data/poisson_{name}_kernel.safetensors"));
        let kernel = gilo_core::io::read_mixture(&file).unwrap();
        let domain = Domain::builtin(name).unwrap();
        let settings = SolveSettings::exact(Backend::Cpu);
        let normalised = Solver::new(&kernel, &domain, (128, 128), &settings).unwrap();
        let raw = Solver::new(
            &kernel,
            &domain,
            (128, 128),
            &SolveSettings { normalise: false, boundary_layer: false, ..settings },
        )
        .unwrap();
        let no_layer =
            Solver::new(&kernel, &domain, (128, 128), &SolveSettings { boundary_layer: false, ..settings }).unwrap();
        for f in Harmonic::on(&domain) {
            let unit = f == Harmonic::One;
            let c = harmonic::check(if unit { &raw } else { &normalised }, f, 1024, 0.05).unwrap();
            println!(
                "{name} {}{}: rel L2 {:.4} (worst {:.3}), beyond 0.05: {:.4} (worst {:.3}), rim bias {:+.4}",
                f.name(),
                if unit { " (unnormalised)" } else { "" },
                c.all.rel_l2,
                c.all.worst,
                c.inset.rel_l2,
                c.inset.worst,
                c.rim_bias
            );
            let (inset_bound, all_bound) = match f {
                Harmonic::One => (unit_inset, unit_all),
                Harmonic::SlitAngle => SLIT_ANGLE_BOUNDS,
                _ => (inset_bound, all_bound),
            };
            assert!(c.inset.rel_l2 <= inset_bound, "{name} {}: {} beyond the inset", f.name(), c.inset.rel_l2);
            assert!(c.all.rel_l2 <= all_bound, "{name} {}: {} over the interior", f.name(), c.all.rel_l2);
            if !unit {
                // The boundary layer must lower the error over the interior (it leaves the inset
                // alone): measured 3–40% lower on every kernel and function.
                let plain = harmonic::check(&no_layer, f, 1024, 0.05).unwrap().all.rel_l2;
                assert!(c.all.rel_l2 < plain, "{name} {}: {} with the layer, {plain} without", f.name(), c.all.rel_l2);
            }
        }
    }
}

#[test]
fn demo_writes_a_complete_report() {
    let d = dir("poisson-demo");
    let out = d.join("demo");
    let o = gilo(&[
        "poisson",
        "demo",
        "--out",
        &out.display().to_string(),
        "--sizes",
        "40",
        "--reference-walks",
        "128",
        "--timing-sizes",
        "32,64",
    ]);
    let summary = json(&o);
    assert!(summary["seconds"].as_f64().unwrap() > 0.0);
    let report: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
    for domain in ["disk", "star", "occluder", "open-curve", "octopus"] {
        let r = &report[domain];
        let accuracy = r["accuracy"].as_array().unwrap();
        // The slit's two faces get a case of their own.
        assert_eq!(accuracy.len(), if domain == "open-curve" { 4 } else { 3 });
        for case in accuracy {
            let err = case["rel_l2"].as_f64().unwrap();
            assert!(err.is_finite() && err < 0.5, "{domain}: {case}");
            let ratio = case["equal_error_time_ratio"].as_f64().unwrap();
            // On the disk the reference is exact, so WoS needs more than our time to match us.
            assert!(ratio.is_finite() && (domain != "disk" || ratio > 1.0), "{domain}: {case}");
        }
        // Five spikes at the demo size and twice it, on the disk only.
        let spikes = r["spikes"].as_array().map_or(0, Vec::len);
        assert_eq!(spikes, if domain == "disk" { 10 } else { 0 });
        let culling = r["culling"].as_array().unwrap();
        assert_eq!(culling.len(), 7);
        assert!(culling[1]["kept_fraction"].as_f64().unwrap() < 1.0);
        // The rasteriser budgets (1e-4 and 1e-3 of Σ|w| in L1) barely move the solution, and
        // the conditional solve (the last row) sums every pair.
        for row in &culling[4..6] {
            let change = row["rel_l2_vs_unculled"].as_f64().unwrap();
            assert!(row["budget"].is_f64() && change < 0.02, "{domain}: {row}");
        }
        // Exact harmonic solutions: three functions (four with the slit angle on the slit), finite
        // errors, every error map written (named by the function's index in Harmonic::on).
        let harmonic = r["harmonic"].as_array().unwrap();
        assert_eq!(harmonic.len(), if domain == "open-curve" { 4 } else { 3 });
        for (k, h) in harmonic.iter().enumerate() {
            let err = h["rel_l2"].as_f64().unwrap();
            assert!(err.is_finite() && err < 0.2, "{domain}: {h}");
            assert!(out.join(domain).join(format!("harmonic_error_{}_40.png", k + 1)).exists(), "{domain}: {h}");
        }
        let conditional = culling[6]["rel_l2_vs_unculled"].as_f64().unwrap();
        assert!(conditional < 1e-3, "{domain}: the conditional solve moved u by {conditional}");
        let timings = r["timings"]["rows"].as_array().unwrap();
        assert_eq!(timings.len(), 8);
        assert!(timings.iter().all(|t| t["cpu_conditional_seconds"].as_f64().is_some_and(|s| s > 0.0)));
        assert_eq!(r["baselines"].as_array().unwrap().len(), 3);
        for f in [
            "case0_40_ours.png",
            "case0_40_wos.png",
            "case0_40_reference.png",
            "case0_40_error_ours.png",
            "case2_40_error_wos.png",
        ] {
            assert!(out.join(domain).join(f).exists(), "{domain}/{f}");
        }
    }
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(html.contains("<svg") && html.contains("disk/case1_40_ours.png") && !html.contains("NaN"));
}

/// `gilo poisson fit` shares the checkpointed loop of `gilo fit`: a finished fit removes its
/// checkpoint, and `--resume` without one is an error naming the checkpoint file.
#[test]
fn poisson_fit_checkpoints_beside_the_output() {
    let d = dir("poisson-ckpt");
    let (reference, kernel) = (path(&d, "ref.safetensors"), path(&d, "k.json"));
    run("poisson reference --domain square --res 12 --z-bins 8 --walks 50 -o", &[&reference]);
    run(
        "poisson fit --domain square --gaussians 8 --iters 30 --checkpoint-every 10 --reference",
        &[&reference, "-o", &kernel],
    );
    assert!(Path::new(&kernel).exists() && !d.join("k.json.checkpoint.json").exists());
    let o = gilo(&[
        "poisson",
        "fit",
        "--domain",
        "square",
        "--gaussians",
        "8",
        "--resume",
        "--reference",
        &reference,
        "-o",
        &kernel,
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("k.json.checkpoint.json"), "{err}");
}
