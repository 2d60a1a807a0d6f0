//! Throughput figures for `gilo bench raster` and `benches/raster.rs`: lobes/s and
//! Gaussian-pixel evaluations/s of the CPU path, the CPU path against a naive loop that
//! evaluates every lobe at every pixel, the GPU pipeline (lavapipe in CI) against the CPU path,
//! and an estimate of the fraction of the machine's f32 vector peak the CPU kernel reaches.
//!
//! An *evaluation* is one lobe evaluated at one pixel (`16` per tile row the kernel does not skip;
//! 256 per (tile, lobe) pair on the GPU, which does not skip rows).

use crate::Filter;
use crate::cpu::SimdLevel;
use crate::lobe::{self, pixel_weight};
use crate::options::{Backend, RenderOptions};
use crate::render::render_mixture_report;
use gilo_core::{Mixture, Result};
use rayon::prelude::*;
use serde_json::{Value, json};
use std::time::Instant;

/// Vector operations per evaluation in the CPU kernel with C = 3 (count of the f32 lane
/// operations in `tile_kernel`: whitening 4, q 3, exponent argument 2, `exp_approx` 19, taper 8,
/// product 1, accumulate 6; loads/stores and per-row/per-lobe setup not counted).
pub const OPS_PER_EVAL_RGB: f64 = 43.0;

/// The benchmark mixture: `n` RGB lobes uniform on [0,1]², world σ ∈ [0.5, 4]/512 per axis,
/// random orientation, weights in [0.2, 1] (so lobes are 0.5–4 px at 512² and 2–16 px at 2048²).
pub fn bench_mixture(n: usize, seed: u64) -> Result<Mixture> {
    bench_mixture_sigma(n, seed, 0.5 / 512.0, 4.0 / 512.0)
}

/// As [`bench_mixture`] with world σ per axis uniform in `[smin, smax]`.
pub fn bench_mixture_sigma(n: usize, seed: u64, smin: f64, smax: f64) -> Result<Mixture> {
    let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let mut next = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut m = Mixture::new(2, 3)?;
    for _ in 0..n {
        let w = [0.2 + 0.8 * next(), 0.2 + 0.8 * next(), 0.2 + 0.8 * next()];
        let mean = [next(), next()];
        let (a, b) = (smin + (smax - smin) * next(), smin + (smax - smin) * next());
        let t = std::f64::consts::PI * next();
        let (c, sn) = (t.cos(), t.sin());
        let xx = c * c * a * a + sn * sn * b * b;
        let yy = sn * sn * a * a + c * c * b * b;
        let xy = c * sn * (a * a - b * b);
        m.push(&w, &mean, &[xx, xy, xy, yy])?;
    }
    Ok(m)
}

/// The naive reference: every lobe evaluated at every pixel with the same per-pixel function,
/// no binning (rows in parallel). Returns interleaved W×H×C.
pub fn naive_render(mixture: &Mixture, opts: &RenderOptions) -> Result<Vec<f32>> {
    let frame = opts.frame()?;
    let prepared = lobe::prepare(mixture, &frame, opts.filter, &opts.truncation(mixture)?, None)?;
    let (w, c) = (frame.width as usize, mixture.channels());
    let mut out = vec![0.0f32; frame.pixels() * c];
    out.par_chunks_mut(w * c).enumerate().for_each(|(j, row)| {
        let py = j as f32 + 0.5;
        for l in &prepared.lobes {
            for i in 0..w {
                let v = pixel_weight(l, i as f32 + 0.5 - l.mx, py - l.my);
                for k in 0..c {
                    row[i * c + k] += l.w[k] * v;
                }
            }
        }
    });
    Ok(out)
}

/// What to measure.
#[derive(Debug, Clone)]
pub struct BenchOptions {
    /// Lobe counts of the CPU grid (default 10⁴, 10⁵, 10⁶).
    pub lobes: Vec<usize>,
    /// Square image sides of the CPU grid (default 512, 2048).
    pub sides: Vec<u32>,
    /// Timed repetitions per case (the median is reported).
    pub repeats: usize,
    /// Naive-loop case (lobes, side).
    pub naive: (usize, u32),
    /// GPU-vs-CPU case (lobes, side); `None` skips the GPU.
    pub gpu: Option<(usize, u32)>,
}

impl Default for BenchOptions {
    fn default() -> Self {
        Self {
            lobes: vec![10_000, 100_000, 1_000_000],
            sides: vec![512, 2048],
            repeats: 3,
            naive: (1_000, 256),
            gpu: Some((100_000, 512)),
        }
    }
}

/// One timed render.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchRow {
    /// "cpu", "gpu" or "naive".
    pub backend: String,
    /// Lobes in the mixture.
    pub lobes: usize,
    /// Image side (square).
    pub side: u32,
    /// Median wall time of a full render (prepare, bin, gather), seconds.
    pub seconds: f64,
    /// Gaussian-pixel evaluations per render.
    pub evaluations: u64,
}

impl BenchRow {
    /// Lobes per second.
    pub fn lobes_per_s(&self) -> f64 {
        self.lobes as f64 / self.seconds
    }

    /// Gaussian-pixel evaluations per second.
    pub fn evals_per_s(&self) -> f64 {
        self.evaluations as f64 / self.seconds
    }
}

/// The machine's f32 vector peak as the estimate assumes it.
#[derive(Debug, Clone, PartialEq)]
pub struct Peak {
    /// Cores used by rayon.
    pub cores: usize,
    /// f32 lanes per vector at the SIMD level used.
    pub lanes: usize,
    /// Vector ALU ports per core assumed (2 on AVX-512 server cores).
    pub ports: usize,
    /// Clock in GHz (from /proc/cpuinfo "cpu MHz", else BogoMIPS/2).
    pub ghz: f64,
}

impl Peak {
    /// Lane operations per second: `cores · ports · lanes · GHz · 1e9`.
    pub fn lane_ops_per_s(&self) -> f64 {
        (self.cores * self.ports * self.lanes) as f64 * self.ghz * 1e9
    }
}

/// All figures of one run.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchSummary {
    /// Timed renders: the CPU grid, the naive case (both "naive" and "cpu"), the GPU case.
    pub rows: Vec<BenchRow>,
    /// SIMD level the CPU path used.
    pub simd: SimdLevel,
    /// Assumed peak.
    pub peak: Peak,
    /// GPU adapter name, when the GPU ran.
    pub gpu_adapter: Option<String>,
    /// Max |GPU − CPU| / max|CPU| on the GPU case.
    pub gpu_discrepancy: Option<f64>,
}

fn clock_ghz() -> f64 {
    let info = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let field = |name: &str| {
        info.lines()
            .find(|l| l.starts_with(name))
            .and_then(|l| l.split(':').nth(1))
            .and_then(|v| v.trim().parse::<f64>().ok())
    };
    field("cpu MHz").map(|mhz| mhz / 1000.0).or_else(|| field("bogomips").map(|b| b / 2000.0)).unwrap_or(2.0)
}

fn time_render(mixture: &Mixture, opts: &RenderOptions, repeats: usize) -> Result<(f64, u64, Vec<f32>)> {
    let mut times = Vec::new();
    let mut last = None;
    for _ in 0..repeats.max(1) {
        let start = Instant::now();
        let (img, rep) = render_mixture_report(mixture, opts)?;
        times.push(start.elapsed().as_secs_f64());
        last = Some((rep.stats.evaluations, img.data));
    }
    times.sort_by(f64::total_cmp);
    let (evals, data) = last.unwrap_or_default();
    Ok((times[times.len() / 2], evals, data))
}

fn options(side: u32, backend: Backend) -> RenderOptions {
    let mut o = RenderOptions::new(side, side, [0.0, 0.0, 1.0, 1.0]);
    o.backend = backend;
    o.filter = Filter::Point;
    o
}

/// Runs the measurements of `opts` (CPU grid, naive ratio, GPU ratio when an adapter exists).
pub fn summary(opts: &BenchOptions) -> Result<BenchSummary> {
    let mut rows = Vec::new();
    for &n in &opts.lobes {
        let m = bench_mixture(n, 1)?;
        for &side in &opts.sides {
            let (s, e, _) = time_render(&m, &options(side, Backend::Cpu), opts.repeats)?;
            rows.push(BenchRow { backend: "cpu".into(), lobes: n, side, seconds: s, evaluations: e });
        }
    }
    let (nl, ns) = opts.naive;
    let m = bench_mixture(nl, 2)?;
    let o = options(ns, Backend::Cpu);
    let start = Instant::now();
    naive_render(&m, &o)?;
    let naive_s = start.elapsed().as_secs_f64();
    let (s, e, _) = time_render(&m, &o, opts.repeats)?;
    rows.push(BenchRow {
        backend: "naive".into(),
        lobes: nl,
        side: ns,
        seconds: naive_s,
        evaluations: (nl as u64) * (ns as u64).pow(2),
    });
    rows.push(BenchRow { backend: "cpu".into(), lobes: nl, side: ns, seconds: s, evaluations: e });
    let (mut gpu_adapter, mut gpu_discrepancy) = (None, None);
    if let Some((gl, gs)) = opts.gpu
        && let crate::gpu::Availability::Ready(ctx) = crate::gpu::context()
    {
        let m = bench_mixture(gl, 3)?;
        let (sg, eg, dg) = time_render(&m, &options(gs, Backend::Gpu), opts.repeats)?;
        let (sc, ec, dc) = time_render(&m, &options(gs, Backend::Cpu), opts.repeats)?;
        let scale = dc.iter().fold(0.0f32, |a, v| a.max(v.abs())) as f64;
        let diff = dg.iter().zip(&dc).fold(0.0f32, |a, (x, y)| a.max((x - y).abs())) as f64;
        gpu_discrepancy = Some(diff / scale.max(f64::MIN_POSITIVE));
        gpu_adapter = Some(ctx.info.name.clone());
        rows.push(BenchRow { backend: "gpu".into(), lobes: gl, side: gs, seconds: sg, evaluations: eg });
        rows.push(BenchRow { backend: "cpu".into(), lobes: gl, side: gs, seconds: sc, evaluations: ec });
    }
    let simd = SimdLevel::detect();
    Ok(BenchSummary {
        rows,
        simd,
        peak: Peak { cores: rayon::current_num_threads(), lanes: simd.lanes(), ports: 2, ghz: clock_ghz() },
        gpu_adapter,
        gpu_discrepancy,
    })
}

impl BenchSummary {
    /// The best CPU evaluations/s over the grid rows.
    pub fn best_cpu_evals_per_s(&self) -> f64 {
        self.rows.iter().filter(|r| r.backend == "cpu").map(BenchRow::evals_per_s).fold(0.0, f64::max)
    }

    /// Fraction of the vector peak: `evals/s · OPS_PER_EVAL_RGB / lane_ops_per_s`.
    pub fn peak_fraction(&self) -> f64 {
        self.best_cpu_evals_per_s() * OPS_PER_EVAL_RGB / self.peak.lane_ops_per_s()
    }

    fn pair(&self, backend: &str) -> Option<(&BenchRow, &BenchRow)> {
        let other = self.rows.iter().find(|r| r.backend == backend)?;
        let cpu =
            self.rows.iter().rev().find(|r| r.backend == "cpu" && r.lobes == other.lobes && r.side == other.side)?;
        Some((other, cpu))
    }

    /// Speed-up of the binned CPU path over the naive loop (same case, wall time).
    pub fn naive_ratio(&self) -> Option<f64> {
        self.pair("naive").map(|(n, c)| n.seconds / c.seconds)
    }

    /// GPU wall time over CPU wall time on the GPU case (>1: the GPU is slower).
    pub fn gpu_over_cpu(&self) -> Option<f64> {
        self.pair("gpu").map(|(g, c)| g.seconds / c.seconds)
    }

    /// A human-readable table.
    pub fn table(&self) -> String {
        let mut s = format!(
            "{:<6} {:>9} {:>6} {:>10} {:>12} {:>14}\n",
            "path", "lobes", "side", "seconds", "lobes/s", "evals/s"
        );
        for r in &self.rows {
            s += &format!(
                "{:<6} {:>9} {:>6} {:>10.4} {:>12.3e} {:>14.3e}\n",
                r.backend,
                r.lobes,
                r.side,
                r.seconds,
                r.lobes_per_s(),
                r.evals_per_s()
            );
        }
        if let Some(r) = self.naive_ratio() {
            s += &format!("binned CPU path vs naive every-lobe-every-pixel loop: {r:.1}x faster\n");
        }
        if let (Some(r), Some(a)) = (self.gpu_over_cpu(), &self.gpu_adapter) {
            s += &format!("GPU ({a}) time / CPU time: {r:.2}");
            if let Some(d) = self.gpu_discrepancy {
                s += &format!(", max |GPU−CPU|/max|CPU| = {d:.2e}");
            }
            s += "\n";
        }
        let p = &self.peak;
        s += &format!(
            "CPU {:?}: best {:.3e} evals/s × {OPS_PER_EVAL_RGB} ops/eval vs peak {} cores × {} ports × {} lanes × {:.2} GHz = {:.3e} lane-ops/s → {:.1}% of vector peak\n",
            self.simd,
            self.best_cpu_evals_per_s(),
            p.cores,
            p.ports,
            p.lanes,
            p.ghz,
            p.lane_ops_per_s(),
            100.0 * self.peak_fraction()
        );
        s
    }

    /// The figures as JSON (units in the keys).
    pub fn to_json(&self) -> Value {
        json!({
            "rows": self.rows.iter().map(|r| json!({
                "backend": r.backend, "lobes": r.lobes, "side_px": r.side, "seconds": r.seconds,
                "evaluations": r.evaluations, "lobes_per_s": r.lobes_per_s(), "evals_per_s": r.evals_per_s(),
            })).collect::<Vec<_>>(),
            "simd": format!("{:?}", self.simd),
            "naive_speedup": self.naive_ratio(),
            "gpu_adapter": self.gpu_adapter,
            "gpu_time_over_cpu_time": self.gpu_over_cpu(),
            "gpu_max_rel_discrepancy": self.gpu_discrepancy,
            "ops_per_eval": OPS_PER_EVAL_RGB,
            "peak_lane_ops_per_s": self.peak.lane_ops_per_s(),
            "peak_fraction": self.peak_fraction(),
        })
    }
}
