//! Scratch study: disk kernel accuracy against reference size and lobe count.
use gilo_core::{CullPolicy, Mixture};
use gilo_fit::fit::{Budget, FitConfig};
use gilo_poisson::boundary::eval_periodic;
use gilo_poisson::kernel::fit_kernel;
use gilo_poisson::solve::solve;
use gilo_poisson::{Domain, ReferenceVolume, disk, wos};
use gilo_raster::render::Backend;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

fn lobes(spec: &[(f64, f64, f64)]) -> Mixture {
    let mut g = Mixture::new(1, 1).unwrap();
    for &(w, m, s) in spec {
        g.push(&[w], &[m], &[s * s]).unwrap();
    }
    g
}

fn main() -> gilo_core::Result<()> {
    let a: Vec<String> = std::env::args().skip(1).collect();
    if a.first().map(String::as_str) == Some("eval") {
        let kernel = gilo_core::io::read_mixture(std::path::Path::new(&a[1]))?;
        let domain = Domain::builtin("disk")?;
        let cases = [
            ("wide", lobes(&[(1.0, 0.3, 0.1)])),
            ("spike", lobes(&[(0.2, 0.7, 0.02)])),
            ("sum", lobes(&[(0.5, 0.1, 0.05), (-0.3, 0.45, 0.08), (0.8, 0.8, 0.04), (0.2, 0.98, 0.03)])),
            ("wrap", lobes(&[(0.3, 0.995, 0.025)])),
            ("s0.005", lobes(&[(0.3, 0.005, 0.025)])),
            ("s0.03", lobes(&[(0.3, 0.03, 0.025)])),
            ("s0.125", lobes(&[(0.3, 0.125, 0.025)])),
            ("s0.25", lobes(&[(0.3, 0.25, 0.025)])),
            ("s0.5", lobes(&[(0.3, 0.5, 0.025)])),
            ("s0.9", lobes(&[(0.3, 0.9, 0.025)])),
            ("s0.97", lobes(&[(0.3, 0.97, 0.025)])),
        ];
        for size in [64u32] {
            for (name, g) in &cases {
                let f = |z: f64| eval_periodic(g, z).unwrap();
                let exact = disk::closed_form_image(&f, size, size)?;
                let s = solve(&kernel, g, &domain, (size, size), &CullPolicy::NONE, Backend::Cpu)?;
                let e = |r: f64| disk::rel_l2_within(&s.image, &exact, r).unwrap();
                println!("{size} {name}: {:.4} (r≤0.8 {:.4}, r≤0.9 {:.4})", e(0.95), e(0.8), e(0.9));
            }
        }
        return Ok(());
    }
    let n = |i: usize, d: usize| a.get(i).and_then(|x| x.parse().ok()).unwrap_or(d);
    let (res, bins, walks, nlobes, iters) = (n(0, 48), n(1, 32), n(2, 1000), n(3, 300), n(4, 1500));
    let domain = Domain::builtin("disk")?;
    let path = format!("/tmp/ref_{res}_{bins}_{walks}.safetensors");
    let t = Instant::now();
    let reference = match ReferenceVolume::load(std::path::Path::new(&path)) {
        Ok(r) => r,
        Err(_) => {
            let r = wos::harmonic_measure(&domain, res as u32, res as u32, bins, walks as u32, 1)?;
            r.save(std::path::Path::new(&path))?;
            r
        }
    };
    println!("reference {res}²×{bins}×{walks}: {:.1} s", t.elapsed().as_secs_f64());
    let cases = [
        ("wide", lobes(&[(1.0, 0.3, 0.1)])),
        ("spike", lobes(&[(0.2, 0.7, 0.02)])),
        ("sum", lobes(&[(0.5, 0.1, 0.05), (-0.3, 0.45, 0.08), (0.8, 0.8, 0.04), (0.2, 0.98, 0.03)])),
    ];
    for (name, g) in &cases {
        let f = |z: f64| eval_periodic(g, z).unwrap();
        let exact = disk::closed_form_image(&f, res as u32, res as u32)?;
        let u = reference.integrate(&f);
        println!("floor {name}: {:.4}", disk::rel_l2_within(&u, &exact, 0.95)?);
    }
    if nlobes == 0 {
        return Ok(());
    }
    let env = |k: &str, d: f64| std::env::var(k).ok().and_then(|v| v.parse().ok()).unwrap_or(d);
    let config = FitConfig {
        budget: Budget::Lobes(nlobes),
        iterations: iters,
        seed: 1,
        batch: env("BATCH", 1.0) as usize,
        lr_cholesky: env("LR_CHOL", 1e-2),
        lr_mean: env("LR_MEAN", 2e-3),
        lr_weight: env("LR_W", 2e-2),
        dssim_lambda: env("DSSIM", 0.2),
        tone: if env("LOG", 0.0) > 0.0 { gilo_fit::tone::Tone::Log1p } else { gilo_fit::tone::Tone::Linear },
        ..Default::default()
    };
    println!("{config:?}");
    let t = Instant::now();
    let (kernel, psnr) = fit_kernel(&domain, &reference, config, Backend::Cpu, &AtomicBool::new(false), &mut |p| {
        if p.iteration % 500 == 0 {
            eprintln!("it {} psnr {:?} lobes {}", p.iteration, p.psnr, p.lobes);
        }
    })?;
    println!("fit {nlobes} lobes {iters} iters: {:.1} s, psnr {psnr:.2}", t.elapsed().as_secs_f64());
    gilo_core::io::write_mixture(
        std::path::Path::new(&format!("/tmp/k_{res}_{bins}_{walks}_{nlobes}_{iters}.json")),
        &kernel,
    )?;
    {
        let m = gilo_core::ops::marginal(&kernel, &[0, 1])?;
        let o = gilo_poisson::solve::solve_options(&domain, 16, 16, m.len(), Backend::Cpu)?;
        let img = gilo_raster::render::render_mixture(&m, &o)?;
        for j in 0..16 {
            println!("{}", (0..16).map(|i| format!("{:5.2}", img.data[j * 16 + i])).collect::<Vec<_>>().join(""));
        }
    }
    for size in [64u32, 128] {
        for (name, g) in &cases {
            let f = |z: f64| eval_periodic(g, z).unwrap();
            let exact = disk::closed_form_image(&f, size, size)?;
            let s = solve(&kernel, g, &domain, (size, size), &CullPolicy::NONE, Backend::Cpu)?;
            println!("{size} {name}: {:.4}", disk::rel_l2_within(&s.image, &exact, 0.95)?);
        }
    }
    Ok(())
}
