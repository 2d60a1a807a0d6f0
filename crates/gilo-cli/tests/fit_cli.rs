//! `gilo fit image` end to end: a fit interrupted by SIGINT leaves a valid checkpoint, exits 130,
//! and `--resume` ends at exactly the uninterrupted result; the report is written; bad input
//! exits 2.

use gilo_core::io::read_mixture;
use gilo_core::{Mixture, synthetic::Rng};
use gilo_image::Image;
use gilo_raster::render::{Backend, RenderOptions, render_mixture};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn reference(dir: &Path) -> String {
    let mut rng = Rng::new(3);
    let mut m = Mixture::new(2, 3).unwrap();
    for _ in 0..6 {
        let s = rng.uniform(0.05, 0.12);
        let w = [rng.uniform(0.01, 0.05), rng.uniform(0.01, 0.05), rng.uniform(0.01, 0.05)];
        m.push(&w, &[rng.uniform(0.2, 0.8), rng.uniform(0.2, 0.8)], &[s * s, 0.0, 0.0, s * s]).unwrap();
    }
    let mut o = RenderOptions::new(48, 24, [0.0, 0.0, 1.0, 1.0]);
    o.backend = Backend::Cpu;
    let img: Image = render_mixture(&m, &o).unwrap();
    let p = dir.join("in.exr");
    img.write(&p).unwrap();
    p.display().to_string()
}

fn fit_args<'a>(input: &'a str, out: &'a str) -> Vec<&'a str> {
    vec!["fit", "image", input, "--gaussians", "8", "--iters", "4000", "--checkpoint-every", "5", "-o", out]
}

#[test]
fn sigint_then_resume_matches_an_uninterrupted_fit() {
    let dir = std::env::temp_dir().join(format!("gilo-fitcli-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let input = reference(&dir);
    let (a, b) = (dir.join("a.json").display().to_string(), dir.join("b.json").display().to_string());
    let bin = env!("CARGO_BIN_EXE_gilo");
    let whole = Command::new(bin).args(fit_args(&input, &a)).env("GILO_LOG", "warn").output().unwrap();
    assert!(whole.status.success(), "{}", String::from_utf8_lossy(&whole.stderr));
    assert!(dir.join("report.html").exists() && dir.join("report.json").exists() && dir.join("fitted.png").exists());

    let ckpt = dir.join("b.json.checkpoint.json");
    let mut child =
        Command::new(bin).args(fit_args(&input, &b)).env("GILO_LOG", "warn").stderr(Stdio::piped()).spawn().unwrap();
    let start = Instant::now();
    while !ckpt.exists() && start.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(5));
    }
    std::thread::sleep(Duration::from_millis(100));
    let _ = Command::new("kill").args(["-INT", &child.id().to_string()]).status();
    let status = child.wait().unwrap();
    if status.code() == Some(130) {
        assert!(ckpt.exists(), "interrupt leaves a checkpoint");
        assert!(!Path::new(&b).exists(), "no half-written output");
        let mut resume = fit_args(&input, &b);
        resume.push("--resume");
        let r = Command::new(bin).args(resume).env("GILO_LOG", "warn").output().unwrap();
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    } else {
        assert!(status.success(), "the fit finished before the signal arrived");
    }
    let (ma, mb) = (read_mixture(Path::new(&a)).unwrap(), read_mixture(Path::new(&b)).unwrap());
    assert_eq!((ma.weights(), ma.means(), ma.covs()), (mb.weights(), mb.means(), mb.covs()));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn target_rel_l2_fit_reports_the_error_it_reached() {
    let dir = std::env::temp_dir().join(format!("gilo-fitrel-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let input = reference(&dir);
    let out = dir.join("o.json").display().to_string();
    let args =
        ["fit", "image", &input, "--target-rel-l2", "0.05", "--max-gaussians", "24", "--iters", "600", "-o", &out];
    let o = Command::new(env!("CARGO_BIN_EXE_gilo")).args(args).env("GILO_LOG", "warn").output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let (rel, lobes) = (summary["rel_l2"].as_f64().unwrap(), summary["lobes"].as_u64().unwrap());
    assert!(rel <= 0.05 || lobes == 24, "stopped at rel L2 {rel} with {lobes} lobes");
    let m = read_mixture(Path::new(&out)).unwrap();
    assert_eq!(m.len() as u64, lobes);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn fit_bad_input_exits_2() {
    let dir = std::env::temp_dir().join(format!("gilo-fitbad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let junk = dir.join("junk.exr");
    std::fs::write(&junk, b"not an exr").unwrap();
    let out = dir.join("o.json").display().to_string();
    let bin = env!("CARGO_BIN_EXE_gilo");
    for args in [
        vec!["fit", "image", junk.to_str().unwrap(), "--gaussians", "4", "-o", &out],
        vec!["fit", "image", "missing.png", "--gaussians", "4", "-o", &out],
        vec!["fit", "image", junk.to_str().unwrap(), "-o", &out],
        vec!["fit", "image", junk.to_str().unwrap(), "--gaussians", "4", "--resume", "-o", &out],
        vec!["fit", "image", junk.to_str().unwrap(), "--gaussians", "4", "--target-rel-l2", "0.1", "-o", &out],
    ] {
        let o = Command::new(bin).args(&args).env("GILO_LOG", "warn").output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
        assert!(!Path::new(&out).exists());
    }
    let _ = std::fs::remove_dir_all(&dir);
}
