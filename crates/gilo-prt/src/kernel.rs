//! The 4D transport kernel as an operator: its file, and relighting through it (the paper's
//! §5.2 runtime, issue 12 item 3).
//!
//! **Relighting.** For an environment mixture `g(s, t)` over the octahedral square
//! ([`crate::envfit`]), chart c's lightmap is `u_c(x) = ∫∫ K_c(x, s, t) g(s, t) ds dt`, in
//! closed form ([`gilo_core::ops::apply`], MATH.md §2) against the environment continued past
//! the square's glued edges ([`glued_environment`]): one 2D lobe per kept (kernel, input)
//! pair, culled by mass (the bound) or by 3σ (the paper). A vertex reads its own chart's output
//! lobes at its UV. The lightmap splats every chart in one masked pass (the paper's merging):
//! each output lobe adds only on its own chart's texels ([`PatchMask`]).
//!
//! **File.** A mixture file ([`gilo_core::io`], dim 4, out_dim 2: u, v) whose `meta.prt_kernel`
//! holds `format` = [`KERNEL_TAG`], `chart_lobes`, `atlas_res`, `res`, `channels`, `vertices`,
//! `scene_hash`, per scene vertex `vertex_chart` (−1: in no chart) and `vertex_uv`, and `stats`.

use crate::charts::ChartAtlas;
use crate::envfit::octahedral_folding;
use crate::kernel_fit::{ChartKernels, floats_per_lobe};
use crate::lightmap::DILATION;
use gilo_core::cull::{CullPolicy, CullStats};
use gilo_core::ops::apply;
use gilo_core::{GiloError, Mixture, Result};
use gilo_image::{Filter, Image, MaskImage};
use gilo_raster::render::{Backend, PatchMask, RenderOptions, render_mixture};
use gilo_scene::uv_raster::dilate;
use rayon::prelude::*;
use serde_json::{Value, json};
use std::path::Path;

/// `meta.prt_kernel.format` of a kernel file.
pub const KERNEL_TAG: &str = "gilo-prt-kernel";

/// A fitted transport kernel and the atlas it lives on.
#[derive(Debug, Clone)]
pub struct TransportKernel {
    /// The charts' kernels.
    pub kernels: ChartKernels,
    /// Lightmap atlas resolution N it was fitted on.
    pub atlas_res: u32,
    /// Octahedral resolution R of the transport.
    pub res: usize,
    /// Scene vertices V.
    pub vertices: usize,
    /// The scene hash of the transport.
    pub scene_hash: String,
    /// Per scene vertex: its chart and UV.
    pub vertex_charts: Vec<Option<(u32, [f64; 2])>>,
    /// Fit statistics (seconds, slice errors, ...).
    pub stats: Value,
}

impl TransportKernel {
    /// A kernel over `atlas` from fitted chart kernels.
    pub fn new(kernels: ChartKernels, atlas: &ChartAtlas, res: usize, scene_hash: &str, stats: Value) -> Result<Self> {
        if kernels.chart_lobes.len() != atlas.charts.len() {
            return Err(GiloError::Dimension(format!(
                "{} chart kernels for {} charts",
                kernels.chart_lobes.len(),
                atlas.charts.len()
            )));
        }
        Ok(Self {
            kernels,
            atlas_res: atlas.res,
            res,
            vertices: atlas.scene_vertices.len(),
            scene_hash: scene_hash.into(),
            vertex_charts: atlas.scene_vertices.clone(),
            stats,
        })
    }

    /// Channels C of the kernel.
    pub fn channels(&self) -> usize {
        self.kernels.mixture.channels()
    }

    /// Floats per scene vertex: all lobes' floats over V.
    pub fn floats_per_vertex(&self) -> f64 {
        (self.kernels.mixture.len() * floats_per_lobe(self.channels())) as f64 / self.vertices.max(1) as f64
    }

    /// Applies every chart's kernel to `env` (2D, over the octahedral square): the output lobes
    /// over UV, the chart of each, and the culling statistics summed over the charts.
    pub fn apply(&self, env: &Mixture, policy: &CullPolicy) -> Result<LitCharts> {
        if env.dim() != 2 || env.out_dim().is_some() || !matches!(env.channels(), 1 | 3) {
            return Err(GiloError::Dimension(format!(
                "the environment must be a 2-d mixture of 1 or 3 channels, not {}-d with {} channels",
                env.dim(),
                env.channels()
            )));
        }
        let env = glued_environment(env)?;
        let parts = (0..self.kernels.chart_lobes.len())
            .into_par_iter()
            .map(|c| apply(&self.kernels.chart(c)?, &env, policy))
            .collect::<Result<Vec<_>>>()?;
        let channels = parts.first().map_or(env.channels(), |(m, _)| m.channels());
        let mut lobes = Mixture::new(2, channels)?;
        let mut chart_of_lobe = Vec::new();
        let mut stats = Vec::with_capacity(parts.len());
        for (c, (m, s)) in parts.into_iter().enumerate() {
            lobes.extend_from(&m)?;
            chart_of_lobe.extend(std::iter::repeat_n(c as u32, m.len()));
            stats.push(s);
        }
        let stats = CullStats::sum(channels, &stats)?;
        Ok(LitCharts { lobes, chart_of_lobe, stats })
    }

    /// Each scene vertex's exit radiance: its chart's output lobes evaluated at its UV (RGB;
    /// one channel is broadcast), through a [`PointSampler`] per chart. A vertex in no chart is
    /// an error.
    pub fn vertex_radiance(&self, lit: &LitCharts) -> Result<Vec<[f64; 3]>> {
        let charts = self.kernels.chart_lobes.len();
        let mut per_chart = vec![Vec::new(); charts];
        for (i, &c) in lit.chart_of_lobe.iter().enumerate() {
            per_chart
                .get_mut(c as usize)
                .ok_or_else(|| GiloError::Dimension(format!("lobe {i} is of chart {c}; the kernel has {charts}")))?
                .push(i);
        }
        let samplers = per_chart.par_iter().map(|lobes| PointSampler::new(&lit.lobes, lobes)).collect::<Vec<_>>();
        let c = lit.lobes.channels();
        self.vertex_charts
            .par_iter()
            .enumerate()
            .map(|(v, chart)| {
                let (chart, uv) =
                    chart.ok_or_else(|| GiloError::InvalidArgument(format!("vertex {v} lies in no chart")))?;
                let value = samplers[chart as usize].eval(&lit.lobes, uv);
                Ok([0, 1, 2].map(|ch| value[if c == 1 { 0 } else { ch }]))
            })
            .collect()
    }

    /// The N×N lightmap of `lit` in one masked pass over every chart: point samples at texel
    /// centres, each lobe on its own chart's texels, `budget` as the rasteriser's error budget;
    /// then dilated [`DILATION`] texels past the charts, as [`crate::lightmap`] bakes.
    pub fn splat_lightmap(
        &self,
        atlas: &ChartAtlas,
        lit: &LitCharts,
        backend: Backend,
        budget: Option<f64>,
    ) -> Result<Image> {
        if atlas.res != self.atlas_res || atlas.charts.len() != self.kernels.chart_lobes.len() {
            return Err(GiloError::InvalidArgument(format!(
                "the atlas ({}², {} charts) is not the kernel's ({}², {} charts)",
                atlas.res,
                atlas.charts.len(),
                self.atlas_res,
                self.kernels.chart_lobes.len()
            )));
        }
        let n = atlas.res;
        let mut options = RenderOptions::new(n, n, [0.0, 0.0, 1.0, 1.0]);
        options.backend = backend;
        options.filter = Filter::Point;
        options.budget = budget;
        let ids: Vec<u32> = atlas.texel_charts.iter().map(|c| c.unwrap_or(u32::MAX)).collect();
        options.mask =
            Some(PatchMask { mask: MaskImage { width: n, height: n, ids }, patch_ids: lit.chart_of_lobe.clone() });
        let mut image = render_mixture(&lit.lobes, &options)?;
        let mut mask = atlas.texel_charts.clone();
        dilate(&mut image, &mut mask, DILATION)?;
        Ok(image)
    }
}

/// Half-width, in a lobe's largest marginal σ, of the band around the square in which its
/// images are kept by [`glued_environment`].
pub const IMAGE_BAND_SIGMAS: f64 = 6.0;

/// The environment as the closed-form apply must see it over the whole plane: the folded
/// extension `L(fold(s, t))` of the radiance on the square, whose edges are glued
/// ([`octahedral_folding`]). It keeps the lobes centred in the square (a `gilo prt env` file's
/// fitted lobes; the images it wrote, centred outside, are dropped) and adds each one's images
/// under every map of the gluing that come within [`IMAGE_BAND_SIGMAS`] of the square. The file
/// keeps only the images that reach the square, but a kernel lobe near an edge also reads the
/// environment just past it.
pub fn glued_environment(env: &Mixture) -> Result<Mixture> {
    let maps = octahedral_folding().maps;
    let mut out = Mixture::new(2, env.channels())?;
    let inside = |p: &[f64]| (0.0..=1.0).contains(&p[0]) && (0.0..=1.0).contains(&p[1]);
    for l in env.lobes().filter(|l| inside(l.mean)) {
        out.push(l.weight, l.mean, l.cov)?;
        let band = IMAGE_BAND_SIGMAS * l.cov[0].max(l.cov[3]).sqrt();
        for map in &maps {
            let image = [map.sign * l.mean[0] + map.offset[0], map.sign * l.mean[1] + map.offset[1]];
            if image.iter().all(|&x| (-band..=1.0 + band).contains(&x)) {
                out.push(l.weight, &image, l.cov)?;
            }
        }
    }
    Ok(out)
}

/// The relit charts: output lobes over UV and the chart of each.
#[derive(Debug, Clone)]
pub struct LitCharts {
    /// 2D output lobes, charts in order.
    pub lobes: Mixture,
    /// The chart of each lobe.
    pub chart_of_lobe: Vec<u32>,
    /// Culling statistics over every chart.
    pub stats: CullStats,
}

/// Writes a kernel file atomically.
pub fn write_kernel(path: &Path, k: &TransportKernel) -> Result<()> {
    let mut m = k.kernels.mixture.clone();
    let chart: Vec<i64> = k.vertex_charts.iter().map(|c| c.map_or(-1, |(c, _)| c as i64)).collect();
    let uv: Vec<[f64; 2]> = k.vertex_charts.iter().map(|c| c.map_or([0.0; 2], |(_, uv)| uv)).collect();
    m.meta.insert(
        "prt_kernel".into(),
        json!({"format": KERNEL_TAG, "chart_lobes": k.kernels.chart_lobes, "atlas_res": k.atlas_res, "res": k.res,
               "channels": k.channels(), "vertices": k.vertices, "scene_hash": k.scene_hash,
               "vertex_chart": chart, "vertex_uv": uv, "stats": k.stats}),
    );
    gilo_core::io::write_mixture(path, &m)
}

/// Whether `path` is a mixture file holding a transport kernel (a cheap look at its header;
/// false for anything else, which the operator reader then names).
pub fn is_kernel_file(path: &Path) -> bool {
    header_meta(path).is_some_and(|meta| meta["prt_kernel"]["format"] == KERNEL_TAG)
}

/// The JSON `meta` of a safetensors file's header, reading only the header (a transport may be
/// a gigabyte).
fn header_meta(path: &Path) -> Option<Value> {
    use std::io::Read;
    let mut file = std::fs::File::open(path).ok()?;
    let mut length = [0u8; 8];
    file.read_exact(&mut length).ok()?;
    let length = u64::from_le_bytes(length);
    if length > 1 << 30 {
        return None;
    }
    let mut header = vec![0u8; length as usize];
    file.read_exact(&mut header).ok()?;
    let header: Value = serde_json::from_slice(&header).ok()?;
    serde_json::from_str(header["__metadata__"]["meta"].as_str()?).ok()
}

/// Reads a kernel file; errors name the file.
pub fn read_kernel(path: &Path) -> Result<TransportKernel> {
    parse_kernel(gilo_core::io::read_mixture(path)?).map_err(|e| e.in_file(path))
}

fn parse_kernel(mut m: Mixture) -> Result<TransportKernel> {
    let bad = |what: &str| GiloError::Format(format!("not a {KERNEL_TAG} file: {what}"));
    let meta = m.meta.remove("prt_kernel").ok_or_else(|| bad("no meta.prt_kernel"))?;
    if meta["format"] != KERNEL_TAG {
        return Err(bad("meta.prt_kernel.format"));
    }
    let uint = |k: &str| meta[k].as_u64().map(|v| v as usize).ok_or_else(|| bad(&format!("meta.prt_kernel.{k}")));
    let chart_lobes: Vec<usize> =
        serde_json::from_value(meta["chart_lobes"].clone()).map_err(|_| bad("meta.prt_kernel.chart_lobes"))?;
    let charts: Vec<i64> =
        serde_json::from_value(meta["vertex_chart"].clone()).map_err(|_| bad("meta.prt_kernel.vertex_chart"))?;
    let uvs: Vec<[f64; 2]> =
        serde_json::from_value(meta["vertex_uv"].clone()).map_err(|_| bad("meta.prt_kernel.vertex_uv"))?;
    let vertices = uint("vertices")?;
    if m.dim() != 4 || m.out_dim() != Some(2) || chart_lobes.iter().sum::<usize>() != m.len() {
        return Err(bad("the mixture is not 4-d with out_dim 2, or its lobes are not the charts' sum"));
    }
    if charts.len() != vertices || uvs.len() != vertices || charts.iter().any(|&c| c >= chart_lobes.len() as i64) {
        return Err(bad("the per-vertex charts and UVs do not match the vertex and chart counts"));
    }
    let vertex_charts = charts.iter().zip(&uvs).map(|(&c, &uv)| (c >= 0).then_some((c as u32, uv))).collect();
    Ok(TransportKernel {
        kernels: ChartKernels { mixture: m, chart_lobes },
        atlas_res: uint("atlas_res")? as u32,
        res: uint("res")?,
        vertices,
        scene_hash: meta["scene_hash"].as_str().ok_or_else(|| bad("meta.prt_kernel.scene_hash"))?.into(),
        vertex_charts,
        stats: meta["stats"].clone(),
    })
}

/// Cells per side of a [`PointSampler`]'s grid.
const SAMPLER_CELLS: usize = 32;

/// Standard deviations along each axis within which a [`PointSampler`] evaluates a lobe
/// (beyond, a 2D Gaussian holds below `e^{-SAMPLER_SIGMAS²/2}` ≈ 2·10⁻⁸ of its peak).
pub const SAMPLER_SIGMAS: f64 = 6.0;

/// Evaluates a set of 2D lobes at scattered points: each lobe is listed in the cells of a grid
/// over the lobes' extent that its ±[`SAMPLER_SIGMAS`] box meets, and a point sums the lobes
/// of its cell.
pub struct PointSampler {
    rect: [f64; 4],
    cells: Vec<Vec<usize>>,
}

impl PointSampler {
    /// The sampler of lobes `lobes` (indices into `m`, which is 2D).
    pub fn new(m: &Mixture, lobes: &[usize]) -> Self {
        let boxes: Vec<[f64; 4]> = lobes
            .iter()
            .map(|&i| {
                let l = m.lobe(i);
                let (rx, ry) = (SAMPLER_SIGMAS * l.cov[0].sqrt(), SAMPLER_SIGMAS * l.cov[3].sqrt());
                [l.mean[0] - rx, l.mean[1] - ry, l.mean[0] + rx, l.mean[1] + ry]
            })
            .collect();
        let rect = boxes.iter().fold([f64::MAX, f64::MAX, f64::MIN, f64::MIN], |r, b| {
            [r[0].min(b[0]), r[1].min(b[1]), r[2].max(b[2]), r[3].max(b[3])]
        });
        let mut cells = vec![Vec::new(); SAMPLER_CELLS * SAMPLER_CELLS];
        let sampler = Self { rect, cells: Vec::new() };
        for (b, &i) in boxes.iter().zip(lobes) {
            let ([x0, y0], [x1, y1]) = (sampler.cell([b[0], b[1]]), sampler.cell([b[2], b[3]]));
            for y in y0..=y1 {
                for x in x0..=x1 {
                    cells[y * SAMPLER_CELLS + x].push(i);
                }
            }
        }
        Self { cells, ..sampler }
    }

    fn cell(&self, p: [f64; 2]) -> [usize; 2] {
        let [x0, y0, x1, y1] = self.rect;
        let at = |v: f64, lo: f64, hi: f64| {
            (((v - lo) / (hi - lo).max(f64::MIN_POSITIVE)) * SAMPLER_CELLS as f64)
                .floor()
                .clamp(0.0, (SAMPLER_CELLS - 1) as f64) as usize
        };
        [at(p[0], x0, x1), at(p[1], y0, y1)]
    }

    /// The sum of the lobes at `p`, per channel.
    pub fn eval(&self, m: &Mixture, p: [f64; 2]) -> Vec<f64> {
        let mut out = vec![0.0; m.channels()];
        let [x0, y0, x1, y1] = self.rect;
        if self.cells.is_empty() || p[0] < x0 || p[0] > x1 || p[1] < y0 || p[1] > y1 {
            return out;
        }
        let [cx, cy] = self.cell(p);
        for &i in &self.cells[cy * SAMPLER_CELLS + cx] {
            let l = m.lobe(i);
            let (a, b, d) = (l.cov[0], l.cov[1], l.cov[3]);
            let det = a * d - b * b;
            let (dx, dy) = (p[0] - l.mean[0], p[1] - l.mean[1]);
            let q = (d * dx * dx - 2.0 * b * dx * dy + a * dy * dy) / det;
            let g = (-0.5 * q).exp() / (2.0 * std::f64::consts::PI * det.sqrt());
            for (o, w) in out.iter_mut().zip(l.weight) {
                *o += w * g;
            }
        }
        out
    }
}
