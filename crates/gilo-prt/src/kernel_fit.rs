//! Fitting the 4D transport kernel `K(u, v, s, t)` of each chart from two slicings (the paper's
//! §5.2, issue 12): lightmap UV `(u, v)` × the octahedral square `(s, t)`, so that a vertex at UV
//! `x` relights as `B = ∫∫ K(x, s, t) L(s, t) ds dt` ([`crate::transport`]'s `T_v`).
//!
//! * **Direction slice** `k` (kind 0): `K(u, v | s_k, t_k)` at the centre of octahedral texel k,
//!   the chart's lightmap interpolated from the vertex transports `T_v[k]` by the atlas
//!   rasteriser ([`ChartAtlas`]), under the chart's texel mask, point-sampled at texel centres.
//!   The fit sees no more than the baselines: the per-vertex transport.
//! * **Vertex slice** `j` (kind 1): `K(s, t | u_j, v_j) = T_v`, the R×R texel means, with the
//!   square's edges glued ([`octahedral_folding`]) as for the environment fits: a lobe past an
//!   edge counts through its images. The closed-form apply then integrates over the plane
//!   against the environment mixture, whose fold images extend it past the edges the same way.
//!
//! Slices are made when drawn ([`Slicer::keep_prepared`] is false), never all held: a 20k-vertex
//! mesh at R = 64 is 80M floats per channel. The fitter draws the two kinds in turn
//! ([`SliceChoice::AlternateKinds`]), each chart with its own seeded fit.

use crate::charts::{Chart, ChartAtlas};
use crate::envfit::{fold_with_sign, octahedral_folding};
use crate::transport::Transport;
use gilo_core::{GiloError, Mixture, Result};
use gilo_fit::fit::{Budget, FitConfig, Fitter, Objective, Outcome, SliceChoice};
use gilo_fit::slice::SliceSpec;
use gilo_fit::slicer::{Slice, Slicer};
use gilo_fit::tone::Tone;
use gilo_image::{Filter, Image};
use gilo_raster::render::Backend;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use serde_json::json;
use std::path::Path;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// Floats of one 4D lobe: mean 4, covariance 10 (symmetric), and C weights.
pub fn floats_per_lobe(channels: usize) -> usize {
    4 + 10 + channels
}

/// The reference slices of one chart's kernel.
pub struct ChartSlicer<'a> {
    transport: &'a Transport,
    chart: &'a Chart,
    uv_rect: [f64; 4],
}

impl<'a> ChartSlicer<'a> {
    /// The slicer of chart `c` of `atlas` over `transport` (which must hold every scene vertex).
    pub fn new(transport: &'a Transport, atlas: &'a ChartAtlas, c: usize) -> Result<Self> {
        let chart = atlas.charts.get(c).ok_or_else(|| GiloError::InvalidArgument(format!("no chart {c}")))?;
        if chart.vertices.is_empty() || chart.texels.is_empty() {
            return Err(GiloError::InvalidArgument(format!("chart {c} has no vertices or texels")));
        }
        if let Some(v) = chart.vertices.iter().find(|v| v.scene as usize >= transport.vertices) {
            return Err(GiloError::Dimension(format!(
                "the chart needs vertex {} but the transport has {}",
                v.scene, transport.vertices
            )));
        }
        Ok(Self { transport, chart, uv_rect: atlas.uv_rect(c) })
    }

    fn directions(&self) -> usize {
        self.transport.res * self.transport.res
    }

    fn direction_slice(&self, k: usize) -> Result<Slice> {
        let (r, c) = (self.transport.res, self.transport.channels);
        let [i0, j0, i1, j1] = self.chart.rect;
        let (w, h) = ((i1 - i0) as usize, (j1 - j0) as usize);
        let mut data = vec![0.0f32; w * h * c];
        let mut mask = vec![0.0f32; w * h];
        for t in &self.chart.texels {
            let p = (t.texel[1] - j0) as usize * w + (t.texel[0] - i0) as usize;
            mask[p] = 1.0;
            for (&v, &b) in t.vertices.iter().zip(&t.barycentric) {
                let values = &self.transport.vertex(v as usize)[k * c..(k + 1) * c];
                for (o, x) in data[p * c..(p + 1) * c].iter_mut().zip(values) {
                    *o += b * x;
                }
            }
        }
        let centre = [(k % r) as f64 + 0.5, (k / r) as f64 + 0.5].map(|x| x / r as f64);
        Ok(Slice {
            spec: SliceSpec::condition(4, &[2, 3], &centre)?,
            reference: Image::from_data(w as u32, h as u32, c, data)?,
            mask: Some(mask),
            domain: self.uv_rect,
            filter: Filter::Point,
            lobe_mask: None,
        })
    }

    fn vertex_slice(&self, j: usize) -> Result<Slice> {
        let v = self.chart.vertices[j];
        let r = self.transport.res as u32;
        Ok(Slice {
            spec: SliceSpec::condition(4, &[0, 1], &v.uv)?.folded(octahedral_folding())?,
            reference: Image::from_data(
                r,
                r,
                self.transport.channels,
                self.transport.vertex(v.scene as usize).to_vec(),
            )?,
            mask: None,
            domain: [0.0, 0.0, 1.0, 1.0],
            filter: Filter::Pixel,
            lobe_mask: None,
        })
    }
}

impl Slicer for ChartSlicer<'_> {
    fn dim(&self) -> usize {
        4
    }
    fn channels(&self) -> usize {
        self.transport.channels
    }
    fn count(&self) -> usize {
        self.directions() + self.chart.vertices.len()
    }
    fn slice(&self, index: usize) -> Result<Slice> {
        match index.checked_sub(self.directions()) {
            None => self.direction_slice(index),
            Some(j) if j < self.chart.vertices.len() => self.vertex_slice(j),
            Some(_) => Err(GiloError::InvalidArgument(format!("slice {index} of {}", self.count()))),
        }
    }
    fn bounds(&self) -> Vec<[f64; 2]> {
        let [u0, v0, u1, v1] = self.uv_rect;
        vec![[u0, u1], [v0, v1], [0.0, 1.0], [0.0, 1.0]]
    }
    fn kinds(&self) -> usize {
        2
    }
    fn kind(&self, index: usize) -> usize {
        usize::from(index >= self.directions())
    }
    fn keep_prepared(&self) -> bool {
        false
    }
}

/// How large the kernel is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum KernelSize {
    /// Floats per scene vertex F: `F·V / floats_per_lobe` lobes in all, split over the charts
    /// by [`share_lobes`], each chart grown to its count coarse to fine ([`Budget::GrowTo`]).
    FloatsPerVertex(f64),
    /// Each chart grows until its slices' relative MSE falls to E (or it holds
    /// [`MAX_LOBES_PER_VERTEX`] lobes per vertex).
    TargetRelMse(f64),
}

/// The lobes every chart gets before the rest is shared by vertex count (fewer when the total
/// is too small): even a chart of one quad needs a few lobes for its clamped cosine over the
/// square, whatever its vertex count.
pub const MIN_CHART_LOBES: usize = 4;

/// `total` lobes over charts of `counts` vertices: [`MIN_CHART_LOBES`] each (or an equal share
/// of `total` when that is less, at least 1), the rest in proportion to the vertex counts
/// (largest remainders first, so the shares sum to the total).
pub fn share_lobes(total: usize, counts: &[usize]) -> Vec<usize> {
    let n = counts.len().max(1);
    let floor = MIN_CHART_LOBES.min(total / n).max(1);
    let rest = total.saturating_sub(floor * n) as f64;
    let all: usize = counts.iter().sum::<usize>().max(1);
    let exact: Vec<f64> = counts.iter().map(|&v| rest * v as f64 / all as f64).collect();
    let mut lobes: Vec<usize> = exact.iter().map(|x| floor + x.floor() as usize).collect();
    let mut order: Vec<usize> = (0..counts.len()).collect();
    order.sort_by(|&a, &b| (exact[b] - exact[b].floor()).total_cmp(&(exact[a] - exact[a].floor())).then(a.cmp(&b)));
    let short = total.saturating_sub(lobes.iter().sum());
    for &c in order.iter().take(short) {
        lobes[c] += 1;
    }
    lobes
}

/// The lobe cap per chart vertex under [`KernelSize::TargetRelMse`] (the paper's initial 5).
pub const MAX_LOBES_PER_VERTEX: usize = 5;

/// What determines a kernel fit besides the transport and the atlas.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KernelFitOptions {
    /// The kernel's size.
    pub size: KernelSize,
    /// Fitter iterations per chart.
    pub iterations: usize,
    /// Seed; chart c fits with seed `seed + c`.
    pub seed: u64,
}

/// Default iterations per chart.
pub const DEFAULT_ITERATIONS: usize = 1500;

impl KernelFitOptions {
    /// Checks the size.
    pub fn check(&self) -> Result<()> {
        let ok = match self.size {
            KernelSize::FloatsPerVertex(f) => f.is_finite() && f > 0.0,
            KernelSize::TargetRelMse(e) => e.is_finite() && e > 0.0 && e < 1.0,
        };
        if !ok || self.iterations == 0 {
            return Err(GiloError::InvalidArgument(format!(
                "kernel fit {self:?}: need F > 0, or 0 < E < 1, and iterations ≥ 1"
            )));
        }
        Ok(())
    }

    /// The lobe budget of each chart of `atlas` for C channels and V scene vertices.
    pub fn budgets(&self, atlas: &ChartAtlas, vertices: usize, channels: usize) -> Vec<Budget> {
        let counts: Vec<usize> = atlas.charts.iter().map(|c| c.vertices.len()).collect();
        match self.size {
            KernelSize::FloatsPerVertex(f) => {
                let total = (f * vertices as f64 / floats_per_lobe(channels) as f64).round() as usize;
                share_lobes(total, &counts).into_iter().map(Budget::GrowTo).collect()
            }
            KernelSize::TargetRelMse(e) => counts
                .iter()
                .map(|&v| Budget::TargetRelL2 { rel_l2: e.sqrt(), max_lobes: (MAX_LOBES_PER_VERTEX * v).max(1) })
                .collect(),
        }
    }

    /// The fitter configuration of chart `c` with `budget`: linear values under L2 (the
    /// relighting error is linear), both slice kinds in turn, four slices a step, and lobes
    /// doubled every 50 iterations while growing (16 lobes reach 2000 in 350 iterations).
    pub fn config(&self, c: usize, budget: Budget) -> FitConfig {
        FitConfig {
            budget,
            iterations: self.iterations,
            seed: self.seed.wrapping_add(c as u64),
            tone: Tone::Linear,
            objective: Objective::L2,
            batch: 4,
            slice_choice: SliceChoice::AlternateKinds,
            densify_every: 50,
            grow_fraction: 1.0,
            checkpoint_every: 0,
            ..Default::default()
        }
    }
}

/// The fitted kernels of every chart, concatenated, with each lobe's chart.
#[derive(Debug, Clone)]
pub struct ChartKernels {
    /// The 4D mixture (out_dim 2: u, v), charts in order.
    pub mixture: Mixture,
    /// Lobes of each chart.
    pub chart_lobes: Vec<usize>,
}

impl ChartKernels {
    /// Joins per-chart mixtures in chart order.
    pub fn join(parts: &[Mixture], channels: usize) -> Result<Self> {
        let mut mixture = Mixture::new_kernel(4, 2, channels)?;
        for p in parts {
            mixture.extend_from(p)?;
        }
        if parts.iter().any(|p| p.dim() != 4) {
            return Err(GiloError::Dimension("chart kernels are 4-d".into()));
        }
        Ok(Self { mixture, chart_lobes: parts.iter().map(Mixture::len).collect() })
    }

    /// Chart c's lobes as a kernel of its own.
    pub fn chart(&self, c: usize) -> Result<Mixture> {
        let start: usize = self.chart_lobes[..c].iter().sum();
        let mut m = Mixture::new_kernel(4, 2, self.mixture.channels())?;
        for i in start..start + self.chart_lobes[c] {
            let l = self.mixture.lobe(i);
            m.push(l.weight, l.mean, l.cov)?;
        }
        Ok(m)
    }
}

/// What one chart's fit reached.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ChartFit {
    /// Lobes.
    pub lobes: usize,
    /// Relative L2 over all the chart's slices, both kinds, as the fitter left it
    /// ([`Fitter::evaluate`]; before the lobes are folded into the square, which leaves the
    /// vertex slices the same function up to the images beyond the first ring).
    pub rel_l2: f64,
    /// Iterations run.
    pub iterations: usize,
}

/// A finished kernel fit: the charts' kernels and what each fit reached.
pub type FittedKernel = (ChartKernels, Vec<ChartFit>);

/// Where a kernel fit keeps its finished charts, and whether it resumes from them.
pub struct Checkpointing<'a> {
    /// The checkpoint file (a mixture file of the finished charts).
    pub path: &'a Path,
    /// Start from the charts the file holds (it must be of the same fit).
    pub resume: bool,
}

/// Fits every chart of `atlas` (in parallel; each chart's fit is seeded and deterministic, so
/// the result does not depend on scheduling). After each chart the finished ones are written
/// to the checkpoint; `stop` ends the fit early with [`Outcome::Interrupted`], keeping them.
/// `progress` is called with the number of charts done.
pub fn fit_kernel(
    transport: &Transport,
    atlas: &ChartAtlas,
    options: &KernelFitOptions,
    backend: Backend,
    checkpoint: Option<Checkpointing<'_>>,
    stop: &AtomicBool,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<(Outcome, Option<FittedKernel>)> {
    options.check()?;
    if let Some(v) = atlas.scene_vertices.iter().position(Option::is_none) {
        return Err(GiloError::InvalidArgument(format!(
            "scene vertex {v} lies in no chart of the atlas (no triangle of area uses it), so no kernel could relight it"
        )));
    }
    let c = transport.channels;
    let budgets = options.budgets(atlas, transport.vertices, c);
    let key = format!(
        "{options:?} R={} C={} V={} transport={:016x} N={} charts={}",
        transport.res,
        c,
        transport.vertices,
        transport_digest(transport),
        atlas.res,
        atlas.charts.len()
    );
    let done: Mutex<Vec<Option<(Mixture, ChartFit)>>> = Mutex::new(match &checkpoint {
        Some(cp) if cp.resume => read_checkpoint(cp.path, &key, atlas.charts.len(), c)?,
        _ => vec![None; atlas.charts.len()],
    });
    let already = done.lock().map_err(poisoned)?.iter().filter(|d| d.is_some()).count();
    progress(already);
    let finished = AtomicUsize::new(already);
    (0..atlas.charts.len()).into_par_iter().try_for_each(|chart| -> Result<()> {
        if done.lock().map_err(poisoned)?[chart].is_some() || stop.load(Ordering::SeqCst) {
            return Ok(());
        }
        let slicer = ChartSlicer::new(transport, atlas, chart)?;
        let mut fitter = Fitter::new(&slicer, options.config(chart, budgets[chart]), backend)?;
        if fitter.run(None, stop, &mut |_| {})? == Outcome::Interrupted {
            return Ok(());
        }
        let mut m = fitter.mixture()?;
        m.set_out_dim(Some(2))?;
        fold_lobes_into_square(&mut m);
        // The fitter's last evaluation (at its end, or where it met its target).
        let rel_l2 = match fitter.state().history.iter().rev().find_map(|h| h.rel_l2) {
            Some(e) => e,
            None => fitter.evaluate()?.rel_l2,
        };
        let fit = ChartFit { lobes: m.len(), rel_l2, iterations: fitter.state().iteration };
        tracing::debug!(chart, vertices = slicer.chart.vertices.len(), ?fit, "chart fitted");
        let mut done = done.lock().map_err(poisoned)?;
        done[chart] = Some((m, fit));
        if let Some(cp) = &checkpoint {
            write_checkpoint(cp.path, &key, &done, c)?;
        }
        progress(finished.fetch_add(1, Ordering::SeqCst) + 1);
        Ok(())
    })?;
    let done = done.into_inner().map_err(poisoned)?;
    if done.iter().any(Option::is_none) {
        return Ok((Outcome::Interrupted, None));
    }
    let (parts, fits): (Vec<Mixture>, Vec<ChartFit>) = done.into_iter().flatten().unzip();
    Ok((Outcome::Finished, Some((ChartKernels::join(&parts, c)?, fits))))
}

/// Moves every lobe whose (s, t) centre lies outside the square to its image inside (the same
/// function on the square, whose edges are glued): the mean by [`fold_with_sign`], and under a
/// half-turn the covariance between (u, v) and (s, t) changes sign. The closed-form apply then
/// meets the environment where its lobes are, not only its fold images near the edges.
pub fn fold_lobes_into_square(m: &mut Mixture) {
    for i in 0..m.len() {
        let mean = &mut m.means_mut()[i * 4..i * 4 + 4];
        let (folded, sign) = fold_with_sign([mean[2], mean[3]]);
        mean[2..].copy_from_slice(&folded);
        if sign < 0.0 {
            let cov = &mut m.covs_mut()[i * 16..i * 16 + 16];
            for (r, k) in [(0, 2), (0, 3), (1, 2), (1, 3)] {
                cov[r * 4 + k] = -cov[r * 4 + k];
                cov[k * 4 + r] = -cov[k * 4 + r];
            }
        }
    }
}

/// FNV-1a over a transport's values (and its shape), so that a checkpoint of another transport
/// is refused.
fn transport_digest(t: &Transport) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let shape = [t.res as u64, t.channels as u64, t.vertices as u64];
    for byte in
        shape.iter().flat_map(|x| x.to_le_bytes()).chain(t.values.iter().flat_map(|v| v.to_bits().to_le_bytes()))
    {
        h = (h ^ byte as u64).wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

fn poisoned<T>(_: T) -> GiloError {
    GiloError::InvalidArgument("a chart fit panicked".into())
}

/// The finished charts so far, as one mixture file whose meta records the fit and each
/// finished chart's lobe count and result.
fn write_checkpoint(path: &Path, key: &str, done: &[Option<(Mixture, ChartFit)>], channels: usize) -> Result<()> {
    let mut m = Mixture::new_kernel(4, 2, channels)?;
    let mut charts = Vec::new();
    for (chart, d) in done.iter().enumerate() {
        if let Some((part, fit)) = d {
            m.extend_from(part)?;
            charts.push(json!({"chart": chart, "fit": fit}));
        }
    }
    m.meta.insert("kernel_fit_checkpoint".into(), json!({"key": key, "charts": charts}));
    gilo_core::io::write_mixture(path, &m)
}

fn read_checkpoint(path: &Path, key: &str, charts: usize, channels: usize) -> Result<Vec<Option<(Mixture, ChartFit)>>> {
    let m = gilo_core::io::read_mixture(path)?;
    let bad = |what: String| GiloError::Format(what).in_file(path);
    let meta = m.meta.get("kernel_fit_checkpoint").ok_or_else(|| bad("not a kernel fit checkpoint".into()))?;
    if meta["key"] != key {
        return Err(GiloError::InvalidArgument(format!(
            "the checkpoint is of another fit ({}), not {key}",
            meta["key"]
        ))
        .in_file(path));
    }
    let entries: Vec<(usize, ChartFit)> = meta["charts"]
        .as_array()
        .ok_or_else(|| bad("no chart list".into()))?
        .iter()
        .map(|e| Ok((e["chart"].as_u64().unwrap_or(u64::MAX) as usize, serde_json::from_value(e["fit"].clone())?)))
        .collect::<std::result::Result<_, serde_json::Error>>()
        .map_err(|e| bad(format!("bad chart list: {e}")))?;
    let mut out = vec![None; charts];
    let mut next = 0;
    for (chart, fit) in entries {
        if chart >= charts || out[chart].is_some() || next + fit.lobes > m.len() || m.channels() != channels {
            return Err(bad(format!("chart {chart} with {} lobes does not fit the file", fit.lobes)));
        }
        let mut part = Mixture::new_kernel(4, 2, m.channels())?;
        for i in next..next + fit.lobes {
            let l = m.lobe(i);
            part.push(l.weight, l.mean, l.cov)?;
        }
        next += fit.lobes;
        out[chart] = Some((part, fit));
    }
    if next != m.len() {
        return Err(bad(format!("the charts hold {next} of the file's {} lobes", m.len())));
    }
    Ok(out)
}
