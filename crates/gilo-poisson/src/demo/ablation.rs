//! The culling ablation and the solve-time table.

use super::{DomainRun, pct, random_input};
use crate::boundary::SpanValues;
use crate::disk;
use crate::solve::{DEFAULT_BUDGET, SolveMethod, SolveSettings};
use gilo_core::{CullPolicy, Result};
use gilo_image::{Image, metrics};
use gilo_raster::gpu::{Availability, context};
use gilo_raster::render::Backend;
use gilo_report::{HtmlPage, median_seconds};
use serde_json::{Value, json};

impl DomainRun<'_> {
    /// Pairs kept, change and solve time of each culling policy and rasteriser budget for 500
    /// input lobes; on the disk also the MSE change against the closed form.
    pub(super) fn culling(&self, page: &mut HtmlPage) -> Result<Value> {
        let size = self.first_size();
        let g = random_input(500, 5)?;
        let mask = self.mask(size)?;
        let mass = |eps: f64| CullPolicy { mass_eps: Some(eps), sigma_k: None };
        let cpu = |cull: CullPolicy, budget: Option<f64>| SolveSettings {
            method: SolveMethod::Pairs,
            cull,
            budget,
            ..SolveSettings::exact(Backend::Cpu)
        };
        let policies: [(&str, SolveSettings); 7] = [
            ("none", cpu(CullPolicy::NONE, None)),
            ("mass ≤ 1e-6", cpu(mass(1e-6), None)),
            ("mass ≤ 1e-4", cpu(mass(1e-4), None)),
            ("3σ overlap", cpu(CullPolicy { mass_eps: None, sigma_k: Some(3.0) }, None)),
            ("mass ≤ 1e-6, budget 1e-4 (default)", cpu(mass(1e-6), Some(1e-4))),
            ("mass ≤ 1e-6, budget 1e-3", cpu(mass(1e-6), Some(1e-3))),
            (
                "conditional: no pairs (the CPU default for 32 input lobes or more)",
                SolveSettings { method: SolveMethod::Conditional, ..SolveSettings::exact(Backend::Cpu) },
            ),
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
        for (name, settings) in &policies {
            let solver = self.solver(size, settings)?;
            let (s, t) = median_seconds(3, || solver.solve(&g))?;
            let mse = match &exact {
                Some(e) => metrics::rel_l2(&s.image, e, Some(&mask))?.powi(2),
                None => f64::NAN,
            };
            let (b_img, b_t, b_mse) = base.get_or_insert_with(|| (s.image.clone(), t, mse)).clone();
            let change = metrics::rel_l2(&s.image, &b_img, Some(&mask))?;
            let kept = s.stats.pairs_kept as f64 / s.stats.pairs_total.max(1) as f64;
            let mse_change = (mse - b_mse) / b_mse;
            rows.push(vec![
                name.to_string(),
                pct(kept),
                format!("{change:.2e}"),
                if mse.is_finite() { format!("{:+.4}%", 100.0 * mse_change) } else { "-".into() },
                format!("{:.2} ms", 1e3 * t),
                format!("{:.1}×", b_t / t),
            ]);
            out.push(json!({"policy": name, "kept_fraction": kept, "rel_l2_vs_unculled": change,
                "relative_mse_change_vs_closed_form": if mse.is_finite() { json!(mse_change) } else { Value::Null },
                "seconds": t, "apply_seconds": s.seconds.0, "splat_seconds": s.seconds.1, "speedup": b_t / t,
                "dropped_mass_bound": s.stats.dropped_mass_bound, "budget": settings.budget}));
        }
        page.subheading(&format!("{}: culling and rasteriser budget, 500 input lobes ({size}²)", self.name));
        page.table(
            &["policy", "pairs kept", "rel L2 vs unculled", "MSE change (closed form)", "solve", "speed-up"],
            &rows,
        );
        Ok(json!(out))
    }

    /// Solve times for 1/10/100/500 input lobes at the timing sizes: CPU with every footprint
    /// whole, CPU and wgpu with the default rasteriser budget. CPU runs are
    /// medians of 3 up to 256², single runs above. On a software adapter (lavapipe), a case whose
    /// CPU time exceeds 1 s is not run: its cell gives the estimate from the lavapipe/CPU ratio
    /// measured at that size, so the demo stays within its time budget.
    pub(super) fn timings(&self, page: &mut HtmlPage) -> Result<Value> {
        let cull = CullPolicy { mass_eps: Some(1e-6), sigma_k: None };
        let settings = |budget: Option<f64>, backend: Backend| SolveSettings {
            method: SolveMethod::Pairs,
            cull,
            budget,
            ..SolveSettings::exact(backend)
        };
        let conditional = SolveSettings { method: SolveMethod::Conditional, ..SolveSettings::exact(Backend::Cpu) };
        let adapter = match context() {
            Availability::Ready(ctx) => Some((ctx.info.name.clone(), ctx.is_software())),
            Availability::Unavailable(why) => {
                tracing::warn!(%why, "no wgpu adapter: CPU timings only");
                None
            }
        };
        let (mut rows, mut out) = (Vec::new(), Vec::new());
        for &size in &self.config.timing_sizes {
            let mut gpu_ratio: Option<f64> = None;
            let budget = Some(DEFAULT_BUDGET);
            let plain = self.solver(size, &settings(None, Backend::Cpu))?;
            let budgeted = self.solver(size, &settings(budget, Backend::Cpu))?;
            let by_lobe = self.solver(size, &conditional)?;
            // Made at the first GPU run of this size (its unit response is splatted on the GPU too).
            let mut gpu = None;
            for n in [1usize, 10, 100, 500] {
                let g = random_input(n, 9)?;
                let runs = if size <= 256 { 3 } else { 1 };
                let (s, t_cpu) = median_seconds(runs, || plain.solve(&g))?;
                let (_, t_budget) = median_seconds(runs, || budgeted.solve(&g))?;
                let (c, t_conditional) = median_seconds(runs, || by_lobe.solve(&g))?;
                let mut row = vec![
                    n.to_string(),
                    format!("{size}²"),
                    s.output.len().to_string(),
                    format!("{:.2} ms", 1e3 * t_cpu),
                    format!("{:.2} ms ({:.1}×)", 1e3 * t_budget, t_cpu / t_budget),
                    format!("{:.2} ms ({:.1}×)", 1e3 * t_conditional, t_cpu / t_conditional),
                ];
                let mut t_gpu = None;
                match &adapter {
                    None => row.push("no adapter".into()),
                    Some((_, true)) if t_budget > 1.0 => row.push(gpu_ratio.map_or("skipped".into(), |r| {
                        format!("skipped (≈{:.0} s at the measured {r:.0}× of CPU)", r * t_budget)
                    })),
                    Some(_) => {
                        let solver = match gpu.take() {
                            Some(s) => s,
                            None => self.solver(size, &settings(budget, Backend::Gpu))?,
                        };
                        let (_, t) = median_seconds(1, || solver.solve(&g))?;
                        gpu = Some(solver);
                        gpu_ratio = Some(t / t_budget);
                        t_gpu = Some(t);
                        row.push(format!("{:.2} ms", 1e3 * t));
                    }
                }
                out.push(json!({"input_lobes": n, "size": size, "output_lobes": s.output.len(),
                    "cpu_seconds": t_cpu, "cpu_budget_seconds": t_budget, "budget": DEFAULT_BUDGET,
                    "apply_seconds": s.seconds.0, "gpu_budget_seconds": t_gpu,
                    "cpu_conditional_seconds": t_conditional, "conditional_table_seconds": c.seconds.0}));
                rows.push(row);
            }
        }
        let adapter_name = adapter
            .as_ref()
            .map_or("none".to_string(), |(n, sw)| format!("{n}{}", if *sw { ", software" } else { "" }));
        page.subheading(&format!(
            "{}: solve time (apply + splat, mass culling 1e-6; the conditional solve splats kernel lobes)",
            self.name
        ));
        page.table(
            &[
                "input lobes",
                "size",
                "output lobes",
                "CPU",
                &format!("CPU, budget {DEFAULT_BUDGET:e}"),
                "CPU, conditional (no pairs, nothing culled)",
                &format!("wgpu ({adapter_name}), budget {DEFAULT_BUDGET:e}"),
            ],
            &rows,
        );
        Ok(json!({"adapter": adapter_name, "rows": out}))
    }
}
