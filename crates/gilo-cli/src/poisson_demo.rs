//! `gilo poisson demo`: the Poisson pipeline on `disk` and `star` with the shipped kernels (or
//! refitted ones), against independent references, written as `report.html` + `report.json`.
//!
//! Per domain:
//! * accuracy on boundary conditions that the fit never saw: the closed form on the disk, a
//!   high-walk-count WoS solve on the star (whose own noise is reported beside the error), and
//!   on the disk narrow spikes at the axes and across the wrap at the demo size and twice it;
//! * WoS at 1…256 walks per pixel for speed against error, WoS at the nearest equal time, and
//!   the WoS time to reach our error (extrapolated as `err ∝ walks^-½` from the largest run);
//! * the culling ablation for 500 input lobes; solve times for 1/10/100/500 input lobes at 256²
//!   and 1024² on the CPU and, when an adapter exists, the wgpu path;
//! * the fixed-basis baselines (Haar top-K, K 1D Gaussians per vertex) at the kernel's float count.

use crate::args::write_json;
use clap::Args;
use gilo_core::synthetic::Rng;
use gilo_core::{CullPolicy, GiloError, Mixture};
use gilo_fit::report::{HtmlPage, svg_plot};
use gilo_image::Image;
use gilo_poisson::baselines::VertexBaseline;
use gilo_poisson::baselines::gauss1d::Gaussians1d;
use gilo_poisson::baselines::haar::HaarTopK;
use gilo_poisson::boundary::{SpanValues, held_out_cases, spike_cases};
use gilo_poisson::kernel::{DISK_RECIPE, STAR_RECIPE, kernel_domain, make_kernel};
use gilo_poisson::solve::{Solution, solve};
use gilo_poisson::{Domain, disk, wos};
use gilo_raster::render::Backend;
use indicatif::ProgressBar;
use serde_json::{Value, json};
use std::path::PathBuf;
use std::time::Instant;

const DISK_KERNEL: &[u8] = include_bytes!("../data/poisson_disk_kernel.safetensors");
const STAR_KERNEL: &[u8] = include_bytes!("../data/poisson_star_kernel.safetensors");

/// Options of `gilo poisson demo`.
#[derive(Args)]
pub struct PoissonDemoArgs {
    /// Output folder (report.html, report.json, images).
    #[arg(long, default_value = "gilo-poisson-demo")]
    out: PathBuf,
    /// Recompute the WoS references and refit both kernels instead of using the shipped ones
    /// (the shipped ones were made this way: about 20 minutes for the disk and 3 for the star here).
    #[arg(long)]
    refit: bool,
    /// Resolution of the accuracy images.
    #[arg(long, default_value_t = 128)]
    size: u32,
    /// Walks per pixel of the star's reference solve.
    #[arg(long, default_value_t = 4096)]
    reference_walks: u32,
    /// Image sizes of the solve-time table.
    #[arg(long, value_delimiter = ',', default_value = "256,1024")]
    timing_sizes: Vec<u32>,
}

/// `n` random narrow input lobes (the culling ablation's input), seeded.
fn random_input(n: usize, seed: u64) -> Result<Mixture, GiloError> {
    let mut rng = Rng::new(seed);
    let mut g = Mixture::new(1, 1)?;
    for _ in 0..n {
        let s = rng.uniform(0.004, 0.03);
        g.push(&[rng.uniform(-0.2, 1.0) / n as f64 * 20.0], &[rng.uniform(0.0, 1.0)], &[s * s])?;
    }
    Ok(g)
}

/// Relative L2 over the pixels where `mask` is set (interior, and r ≤ 0.95 on the disk).
fn rel_l2(u: &Image, reference: &Image, mask: &[bool]) -> f64 {
    let (mut num, mut den) = (0.0, 0.0);
    for ((a, b), m) in u.data.iter().zip(&reference.data).zip(mask) {
        if *m {
            num += (f64::from(*a) - f64::from(*b)).powi(2);
            den += f64::from(*b).powi(2);
        }
    }
    (num / den.max(f64::MIN_POSITIVE)).sqrt()
}

/// The evaluation mask: interior pixels, and on the disk r ≤ 0.95 (the metric).
fn eval_mask(domain: &Domain, disk_like: bool, size: u32) -> Result<Vec<bool>, GiloError> {
    let grid = domain.grid(size, size)?;
    Ok(domain
        .interior(&grid)
        .into_iter()
        .enumerate()
        .map(|(p, inside)| {
            let c = grid.centre_of(p);
            inside && (!disk_like || c[0].hypot(c[1]) <= 0.95)
        })
        .collect())
}

/// A reference solution and its own relative noise (0 for the closed form).
struct Reference {
    image: Image,
    noise: f64,
    seconds: f64,
}

fn reference(
    domain: &Domain,
    is_disk: bool,
    g: &Mixture,
    size: u32,
    walks: u32,
    mask: &[bool],
) -> Result<Reference, GiloError> {
    let values = SpanValues::new(g, &domain.z_spans())?;
    let f = |z: f64| values.eval(z);
    let t = Instant::now();
    if is_disk {
        let image = disk::closed_form_image(&f, size, size)?;
        return Ok(Reference { image, noise: 0.0, seconds: t.elapsed().as_secs_f64() });
    }
    let s = wos::solve(domain, &f, size, size, walks, 7)?;
    let var: f64 = s.std_error.data.iter().zip(mask).filter(|(_, m)| **m).map(|(e, _)| f64::from(*e).powi(2)).sum();
    let energy: f64 = s.image.data.iter().zip(mask).filter(|(_, m)| **m).map(|(u, _)| f64::from(*u).powi(2)).sum();
    Ok(Reference { image: s.image, noise: (var / energy.max(f64::MIN_POSITIVE)).sqrt(), seconds: s.stats.seconds })
}

/// Median wall time of `runs` calls of `f` (the last result is returned).
fn timed<T>(runs: usize, mut f: impl FnMut() -> Result<T, GiloError>) -> Result<(T, f64), GiloError> {
    let mut times = Vec::with_capacity(runs);
    let mut last = None;
    for _ in 0..runs.max(1) {
        let t = Instant::now();
        last = Some(f()?);
        times.push(t.elapsed().as_secs_f64());
    }
    times.sort_by(f64::total_cmp);
    Ok((last.expect("at least one run"), times[times.len() / 2]))
}

fn abs_diff(a: &Image, b: &Image) -> Result<Image, GiloError> {
    let data = a.data.iter().zip(&b.data).map(|(x, y)| (x - y).abs()).collect();
    Image::from_data(a.width, a.height, 1, data)
}

fn fmt_pct(x: f64) -> String {
    format!("{:.2}%", 100.0 * x)
}

/// Everything measured on one domain.
struct DomainRun<'a> {
    name: &'static str,
    domain: Domain,
    kernel: Mixture,
    args: &'a PoissonDemoArgs,
    dir: PathBuf,
    page: &'a mut HtmlPage,
}

impl DomainRun<'_> {
    fn is_disk(&self) -> bool {
        self.name == "disk"
    }

    /// The closed-form solve of `g` at size² pixels.
    fn solve(&self, g: &Mixture, size: u32, policy: &CullPolicy, backend: Backend) -> Result<Solution, GiloError> {
        solve(&self.kernel, g, &self.domain, (size, size), policy, backend)
    }

    fn write_image(&self, image: &Image, file: &str) -> Result<String, GiloError> {
        image.write(&self.dir.join(file))?;
        Ok(format!("{}/{file}", self.name))
    }

    /// Accuracy, WoS comparison and images for every unseen case.
    fn accuracy(&mut self) -> Result<Value, GiloError> {
        let size = self.args.size;
        let mask = eval_mask(&self.domain, self.is_disk(), size)?;
        let policy = CullPolicy::NONE;
        let mut rows = Vec::new();
        let mut out = Vec::new();
        let mut plot: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
        let mut images: Vec<(String, String)> = Vec::new();
        for (k, (case, g)) in held_out_cases()?.into_iter().enumerate() {
            let r = reference(&self.domain, self.is_disk(), &g, size, self.args.reference_walks, &mask)?;
            let (ours, t_ours) = timed(5, || self.solve(&g, size, &policy, Backend::Cpu))?;
            let err = rel_l2(&ours.image, &r.image, &mask);
            let values = SpanValues::new(&g, &self.domain.z_spans())?;
            let f = |z: f64| values.eval(z);
            let mut sweep = Vec::new();
            for walks in [1u32, 4, 16, 64, 256] {
                let s = wos::solve(&self.domain, &f, size, size, walks, 100 + u64::from(walks))?;
                sweep.push((walks, s.stats.seconds, rel_l2(&s.image, &r.image, &mask), s.image));
            }
            let (w_max, t_max, e_max, _) = &sweep[sweep.len() - 1];
            // err ∝ walks^-½, from the largest run, with the reference's noise removed in quadrature.
            let e_wos = (e_max * e_max - r.noise * r.noise).max(0.0).sqrt();
            let e_target = (err * err - r.noise * r.noise).max(1e-6).sqrt();
            let walks_equal_error = f64::from(*w_max) * (e_wos / e_target).powi(2);
            let t_equal_error = t_max * walks_equal_error / f64::from(*w_max);
            let (_, t_wos1, e_wos1, wos1) = &sweep[0];
            rows.push(vec![
                case.to_string(),
                fmt_pct(err),
                fmt_pct(r.noise),
                format!("{:.2} ms", 1e3 * t_ours),
                format!("{:.3} s / {}", t_wos1, fmt_pct(*e_wos1)),
                format!("{walks_equal_error:.0}"),
                format!("{t_equal_error:.1} s"),
                format!("{:.0}×", t_equal_error / t_ours),
            ]);
            out.push(json!({"case": case, "rel_l2": err, "reference_noise": r.noise, "reference_seconds": r.seconds,
                "solve_seconds": t_ours, "output_lobes": ours.output.len(),
                "wos": sweep.iter().map(|(w, t, e, _)| json!({"walks": w, "seconds": t, "rel_l2": e})).collect::<Vec<_>>(),
                "wos_walks_for_equal_error": walks_equal_error, "wos_seconds_for_equal_error": t_equal_error,
                "equal_error_time_ratio": t_equal_error / t_ours}));
            let mut series: Vec<(f64, f64)> = sweep.iter().map(|(_, t, e, _)| (t.log10(), *e)).collect();
            series.sort_by(|a, b| a.0.total_cmp(&b.0));
            plot.push((format!("WoS, {case}"), series));
            plot.push((format!("ours, {case}"), vec![(t_ours.log10(), err)]));
            let tag = format!("case{k}");
            images.push((
                format!("{case}: ours ({:.2} ms)", 1e3 * t_ours),
                self.write_image(&ours.image, &format!("{tag}_ours.png"))?,
            ));
            images.push((
                format!("{case}: WoS 1 walk/pixel ({:.3} s)", t_wos1),
                self.write_image(wos1, &format!("{tag}_wos.png"))?,
            ));
            let ref_label = if self.is_disk() {
                "closed form".to_string()
            } else {
                format!("WoS {} walks", self.args.reference_walks)
            };
            images.push((
                format!("{case}: reference ({ref_label})"),
                self.write_image(&r.image, &format!("{tag}_reference.png"))?,
            ));
            let e1 = abs_diff(&ours.image, &r.image)?;
            let e2 = abs_diff(wos1, &r.image)?;
            let max = |i: &Image| i.data.iter().fold(0.0f32, |a, b| a.max(*b));
            images.push((
                format!("{case}: |ours − reference| (max {:.3})", max(&e1)),
                self.write_image(&e1, &format!("{tag}_error_ours.png"))?,
            ));
            images.push((
                format!("{case}: |WoS − reference| (max {:.3})", max(&e2)),
                self.write_image(&e2, &format!("{tag}_error_wos.png"))?,
            ));
        }
        let metric = if self.is_disk() { "r ≤ 0.95" } else { "interior" };
        self.page.heading(&format!("{}: accuracy on unseen boundary values ({size}², {metric})", self.name));
        self.page.table(
            &[
                "case",
                "ours rel L2",
                "reference noise",
                "ours solve",
                "WoS 1 walk/px",
                "WoS walks for our error",
                "WoS time for our error",
                "time ratio",
            ],
            &rows,
        );
        let series: Vec<(&str, Vec<(f64, f64)>)> = plot.iter().map(|(n, s)| (n.as_str(), s.clone())).collect();
        self.page.figures(&[svg_plot("Speed against error", "log10 seconds", "relative L2", &series, true)]);
        let refs: Vec<(&str, &str)> = images.iter().map(|(a, b)| (a.as_str(), b.as_str())).collect();
        self.page.images(&refs);
        Ok(json!(out))
    }

    /// The disk's narrow spikes at the axes and across the wrap (closed form), at the demo size
    /// and at twice it, which samples between the reference's pixels.
    fn spikes(&mut self) -> Result<Value, GiloError> {
        let sizes = [self.args.size, 2 * self.args.size];
        let mut rows = Vec::new();
        let mut out = Vec::new();
        for (case, g) in spike_cases()? {
            let mut row = vec![case.to_string()];
            let values = SpanValues::new(&g, &self.domain.z_spans())?;
            for size in sizes {
                let f = |z: f64| values.eval(z);
                let exact = disk::closed_form_image(&f, size, size)?;
                let ours = self.solve(&g, size, &CullPolicy::NONE, Backend::Cpu)?;
                let err = disk::rel_l2_within(&ours.image, &exact, 0.95)?;
                row.push(fmt_pct(err));
                out.push(json!({"case": case, "size": size, "rel_l2": err}));
            }
            rows.push(row);
        }
        self.page.heading(&format!("{}: narrow spikes (σ = 0.025) against the closed form, r ≤ 0.95", self.name));
        self.page.table(&["case", &format!("{}²", sizes[0]), &format!("{}²", sizes[1])], &rows);
        Ok(json!(out))
    }

    /// The culling ablation for 500 input lobes.
    fn culling(&mut self) -> Result<Value, GiloError> {
        let size = self.args.size;
        let g = random_input(500, 5)?;
        let mask = eval_mask(&self.domain, self.is_disk(), size)?;
        let policies: [(&str, CullPolicy); 4] = [
            ("none", CullPolicy::NONE),
            ("mass ≤ 1e-6", CullPolicy { mass_eps: Some(1e-6), sigma_k: None }),
            ("mass ≤ 1e-4", CullPolicy { mass_eps: Some(1e-4), sigma_k: None }),
            ("3σ overlap", CullPolicy { mass_eps: None, sigma_k: Some(3.0) }),
        ];
        let exact = if self.is_disk() {
            // 500 narrow lobes: tabulate g finely rather than adapt a quadrature per pixel.
            let values = SpanValues::new(&g, &self.domain.z_spans())?;
            let samples: Vec<f64> = (0..16384).map(|k| values.eval(k as f64 / 16384.0)).collect();
            Some(disk::closed_form_image_tabulated(&samples, size, size)?)
        } else {
            None
        };
        let mut base: Option<(Image, f64, f64)> = None;
        let (mut rows, mut out) = (Vec::new(), Vec::new());
        for (name, policy) in &policies {
            let (s, t) = timed(3, || self.solve(&g, size, policy, Backend::Cpu))?;
            let mse = exact.as_ref().map(|e| rel_l2(&s.image, e, &mask).powi(2)).unwrap_or(f64::NAN);
            let (b_img, b_t, b_mse) = base.get_or_insert_with(|| (s.image.clone(), t, mse)).clone();
            let change = rel_l2(&s.image, &b_img, &mask);
            let kept = s.stats.pairs_kept as f64 / s.stats.pairs_total.max(1) as f64;
            let mse_change = (mse - b_mse) / b_mse;
            rows.push(vec![
                name.to_string(),
                fmt_pct(kept),
                format!("{change:.2e}"),
                if mse.is_finite() { format!("{:+.4}%", 100.0 * mse_change) } else { "-".into() },
                format!("{:.2} ms", 1e3 * t),
                format!("{:.1}×", b_t / t),
            ]);
            out.push(json!({"policy": name, "kept_fraction": kept, "rel_l2_vs_unculled": change,
                "relative_mse_change_vs_closed_form": if mse.is_finite() { json!(mse_change) } else { Value::Null },
                "seconds": t, "speedup": b_t / t, "dropped_mass_bound": s.stats.dropped_mass_bound}));
        }
        self.page.heading(&format!("{}: culling, 500 input lobes ({size}²)", self.name));
        self.page.table(
            &["policy", "pairs kept", "rel L2 vs unculled", "MSE change (closed form)", "solve", "speed-up"],
            &rows,
        );
        Ok(json!(out))
    }

    /// Solve times for 1/10/100/500 input lobes at the timing sizes, CPU and wgpu. CPU runs are
    /// medians of 3 up to 256², single runs above. On a software adapter (lavapipe), a case whose
    /// CPU time exceeds 1 s is not run: its cell gives the estimate from the lavapipe/CPU ratio
    /// measured at that size, so the demo stays within its time budget.
    fn timings(&mut self) -> Result<Value, GiloError> {
        let policy = CullPolicy { mass_eps: Some(1e-6), sigma_k: None };
        let adapter = match gilo_raster::gpu::context() {
            gilo_raster::gpu::Availability::Ready(ctx) => Some((ctx.info.name.clone(), ctx.is_software())),
            gilo_raster::gpu::Availability::Unavailable(why) => {
                tracing::warn!(%why, "no wgpu adapter: CPU timings only");
                None
            }
        };
        let (mut rows, mut out) = (Vec::new(), Vec::new());
        for &size in &self.args.timing_sizes {
            let mut gpu_ratio: Option<f64> = None;
            for n in [1usize, 10, 100, 500] {
                let g = random_input(n, 9)?;
                let runs = if size <= 256 { 3 } else { 1 };
                let (s, t_cpu) = timed(runs, || self.solve(&g, size, &policy, Backend::Cpu))?;
                let mut row = vec![
                    n.to_string(),
                    format!("{size}²"),
                    s.output.len().to_string(),
                    format!("{:.2} ms", 1e3 * t_cpu),
                ];
                let mut t_gpu = None;
                match &adapter {
                    None => row.push("no adapter".into()),
                    Some((_, true)) if t_cpu > 1.0 => row.push(gpu_ratio.map_or("skipped".into(), |r| {
                        format!("skipped (≈{:.0} s at the measured {r:.0}× of CPU)", r * t_cpu)
                    })),
                    Some(_) => {
                        let (_, t) = timed(1, || self.solve(&g, size, &policy, Backend::Gpu))?;
                        gpu_ratio = Some(t / t_cpu);
                        t_gpu = Some(t);
                        row.push(format!("{:.2} ms", 1e3 * t));
                    }
                }
                out.push(json!({"input_lobes": n, "size": size, "output_lobes": s.output.len(),
                    "cpu_seconds": t_cpu, "apply_seconds": s.seconds.0, "gpu_seconds": t_gpu}));
                rows.push(row);
            }
        }
        let adapter_name = adapter
            .as_ref()
            .map_or("none".to_string(), |(n, sw)| format!("{n}{}", if *sw { ", software" } else { "" }));
        self.page.heading(&format!("{}: solve time (apply + splat, mass culling 1e-6)", self.name));
        self.page.table(&["input lobes", "size", "output lobes", "CPU", &format!("wgpu ({adapter_name})")], &rows);
        Ok(json!({"adapter": adapter_name, "rows": out}))
    }

    /// Haar top-K and K 1D Gaussians per vertex at the kernel's float count.
    fn baselines(&mut self) -> Result<Value, GiloError> {
        let (res, nv) = (64u32, 17usize);
        let volume = wos::harmonic_measure(&self.domain, res, res, 64, 2000, 3)?;
        let floats = self.kernel.len() * 10;
        let k_haar = (floats / (2 * nv * nv)).max(1);
        let k_gauss = (floats / (3 * nv * nv)).max(1);
        let haar = HaarTopK::build(&volume, nv, nv, k_haar)?;
        let gauss = Gaussians1d::build(&volume, nv, nv, k_gauss)?;
        let mask = eval_mask(&self.domain, self.is_disk(), res)?;
        let mut errors: Vec<(String, usize, Vec<f64>)> = vec![
            (format!("ours ({} 3D lobes)", self.kernel.len()), floats, vec![]),
            (format!("Haar top-{k_haar} per vertex ({nv}×{nv})"), haar.floats(), vec![]),
            (format!("{k_gauss} 1D Gaussians per vertex ({nv}×{nv})"), gauss.floats(), vec![]),
        ];
        let cases = held_out_cases()?;
        for (_, g) in &cases {
            let r = reference(&self.domain, self.is_disk(), g, res, self.args.reference_walks, &mask)?;
            let values = SpanValues::new(g, &self.domain.z_spans())?;
            let f = |z: f64| values.eval(z);
            let ours = self.solve(g, res, &CullPolicy::NONE, Backend::Cpu)?;
            errors[0].2.push(rel_l2(&ours.image, &r.image, &mask));
            errors[1].2.push(rel_l2(&haar.solve(&f), &r.image, &mask));
            errors[2].2.push(rel_l2(&gauss.solve(&f), &r.image, &mask));
        }
        let mut header = vec!["method", "floats"];
        header.extend(cases.iter().map(|(n, _)| *n));
        let rows: Vec<Vec<String>> = errors
            .iter()
            .map(|(n, f, e)| [n.clone(), f.to_string()].into_iter().chain(e.iter().map(|x| fmt_pct(*x))).collect())
            .collect();
        self.page.heading(&format!("{}: equal-float baselines (relative L2 at {res}²)", self.name));
        self.page.paragraph(&format!(
            "Baselines compress a WoS harmonic measure ({res}², 64 bins, 2000 walks) per vertex and interpolate bilinearly."
        ));
        self.page.table(&header, &rows);
        Ok(json!(errors.iter().map(|(n, f, e)| json!({"method": n, "floats": f, "rel_l2": e})).collect::<Vec<_>>()))
    }
}

/// Runs the demo.
pub fn run(a: PoissonDemoArgs) -> Result<(), GiloError> {
    let start = Instant::now();
    std::fs::create_dir_all(&a.out).map_err(|e| GiloError::Io(e).in_file(&a.out))?;
    let mut page = HtmlPage::new("gilo poisson demo");
    page.paragraph(&format!(
        "Kernels: {}. Errors are relative L2 against the closed form (disk) or a WoS reference (star).",
        if a.refit {
            "refitted in this run"
        } else {
            "shipped in the repository (gilo poisson demo --refit remakes them)"
        }
    ));
    let mut report = serde_json::Map::new();
    let bar = ProgressBar::new(9);
    for (name, bytes, recipe) in [("disk", DISK_KERNEL, DISK_RECIPE), ("star", STAR_KERNEL, STAR_RECIPE)] {
        let domain = Domain::builtin(name)?;
        let kernel = if a.refit {
            bar.set_message(format!("{name}: reference and fit"));
            let (kernel, _) = make_kernel(&domain, &recipe, &mut |_| {})?;
            gilo_core::io::write_mixture(&a.out.join(format!("{name}_kernel.safetensors")), &kernel)?;
            kernel
        } else {
            crate::demo::embedded(&format!("{name}_kernel.safetensors"), bytes)?
        };
        if kernel_domain(&kernel)?.bbox() != domain.bbox() {
            return Err(GiloError::Format(format!("the {name} kernel was fitted for another domain")));
        }
        let dir = a.out.join(name);
        std::fs::create_dir_all(&dir).map_err(|e| GiloError::Io(e).in_file(&dir))?;
        let mut run = DomainRun { name, domain, kernel, args: &a, dir, page: &mut page };
        let mut section = serde_json::Map::new();
        section.insert("kernel_lobes".into(), json!(run.kernel.len()));
        let steps: &[&str] = if name == "disk" {
            &["accuracy", "spikes", "culling", "timings", "baselines"]
        } else {
            &["accuracy", "culling", "timings", "baselines"]
        };
        for &step in steps {
            bar.set_message(format!("{name}: {step}"));
            let value = match step {
                "accuracy" => run.accuracy()?,
                "spikes" => run.spikes()?,
                "culling" => run.culling()?,
                "timings" => run.timings()?,
                _ => run.baselines()?,
            };
            section.insert(step.into(), value);
            bar.inc(1);
        }
        report.insert(name.into(), Value::Object(section));
    }
    bar.finish_and_clear();
    report.insert("seconds".into(), json!(start.elapsed().as_secs_f64()));
    page.paragraph(&format!("Total time {:.0} s.", start.elapsed().as_secs_f64()));
    write_json(&a.out.join("report.json"), &Value::Object(report))?;
    page.write(&a.out.join("report.html"))?;
    println!(
        "{}",
        json!({"report": a.out.join("report.html").display().to_string(), "seconds": start.elapsed().as_secs_f64()})
    );
    Ok(())
}
