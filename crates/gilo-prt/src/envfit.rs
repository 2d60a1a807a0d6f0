//! Environment fits (issue 12, part 1): a 2D Gaussian mixture over the equal-area octahedral
//! square whose value is the radiance, `g(s, t) = L(ω(s, t))`, RGB, with its energy
//! `4π ∫∫_{[0,1]²} g ds dt` equal to the map's `∫ L dω` per channel.
//!
//! 1. The equirect map (turned by the rotation) is resampled to R×R octahedral texel means in
//!    world directions ([`gilo_scene::EnvMap::resample_in_world`]): the fit grid, where the
//!    equirect left/right seam does not exist.
//! 2. gilo-fit's [`Fitter`] fits N lobes to that image with the defaults of `gilo fit image` for
//!    HDR input (log1p tone, L1 + D-SSIM, its linear energy anchor, peak seeding), on a
//!    **folded** slice: the square's edges are glued as the sphere glues them, each edge onto
//!    itself by a half-turn about its midpoint (`(s, t) ↦ (2 − s, 1 − t)` across `s = 1`, and
//!    likewise on every side; two such folds compose to the diagonal translations `(±1, ±1)`).
//!    Every lobe is rendered with its images under these 8 maps ([`octahedral_folding`]), so a
//!    lobe on an edge continues across it instead of meeting a wall, and the mass it spills out
//!    of the square comes back in through its image. The maps are `x ↦ ±x + o`, so an image has
//!    the lobe's covariance and the backward pass is the chain rule through a sign.
//!
//!    2b. The fit continues from there under the linear L2 loss ([`refine_linear`]): the log
//!    curve spreads the lobes over the whole sky, but relighting integrates linear radiance,
//!    so the lobes then move to where the energy is (the stars of a night sky, a lamp).
//! 3. The means are folded back into the square ([`fold_into_square`]; the model is unchanged)
//!    and each lobe's design column is computed **exactly**: its texel means on the R×R grid, the
//!    lobe and its images integrated over every texel ([`box_masses`]), so that the column sums to
//!    the lobe's mass inside the square.
//! 4. The weights are solved again in linear radiance, per channel: non-negative least squares on
//!    the fit grid with the energy as an equality constraint
//!    ([`gilo_fit::weights::nonnegative_weights_with_mass`]). The tone-mapped loss of step 2
//!    under-weights a night sky's few bright pixels; this step cannot, and the constraint holds
//!    to rounding, so energy and colour are kept on every map.
//! 5. The map's brightest texel is made the fit's, by a compact lobe there if need be (see
//!    [`finish_env_fit`]).
//!
//! **The written mixture** is plain: the lobes and their images that bring at least
//! [`IMAGE_MASS`] of the lobe into the square, all as ordinary 2D Gaussians, so any reader
//! evaluates `g` on `[0, 1]²` by summing them and its mass inside the square is the energy
//! ([`mass_in_square`]; the unbounded mass `Σ w` is larger, as images lie partly outside).
//! `meta.provenance.source_lobe` names each lobe's fitted lobe.

use crate::envsample::{EnvSampler, luminance};
use crate::operator::octahedral_env;
use gilo_core::quadrature::gauss_legendre;
use gilo_core::{GiloError, Mixture, Result};
use gilo_fit::curve::erfc;
use gilo_fit::fit::{Budget, FitConfig, Fitter, Objective};
use gilo_fit::slice::{Folding, PointMap, SliceSpec, slice_forward};
use gilo_fit::slicer::ImageSlicer;
use gilo_fit::tone::Tone;
use gilo_fit::weights::nonnegative_weights_with_mass;
use gilo_image::Image;
use rayon::prelude::*;
use serde::Serialize;
use serde_json::{Value, json};
use std::f64::consts::PI;

/// Default octahedral fit grid R (R×R texels).
pub const DEFAULT_RES: usize = 64;

/// Default iterations of the fit under the tone-mapped loss.
pub const DEFAULT_ITERATIONS: usize = 1000;

/// Default iterations of the linear refinement ([`refine_linear`]).
pub const DEFAULT_LINEAR_ITERATIONS: usize = 400;

/// The point maps that glue the octahedral square's edges (module docs): the half-turns about
/// the four edge midpoints and the four diagonal translations, with window `[0, 1]²`.
pub fn octahedral_folding() -> Folding {
    let half_turn = |c: [f64; 2]| PointMap { sign: -1.0, offset: vec![2.0 * c[0], 2.0 * c[1]] };
    let shift = |o: [f64; 2]| PointMap { sign: 1.0, offset: o.to_vec() };
    let mut maps: Vec<PointMap> = [[1.0, 0.5], [0.0, 0.5], [0.5, 1.0], [0.5, 0.0]].map(half_turn).into();
    maps.extend([[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]].map(shift));
    Folding { maps, window: vec![[0.0, 1.0]; 2] }
}

/// A point of the plane folded into `[0, 1]²` by the square's edge gluing (the same direction).
pub fn fold_into_square(p: [f64; 2]) -> [f64; 2] {
    fold_with_sign(p).0
}

/// [`fold_into_square`] with the sign of the composed map's linear part: each step is a
/// half-turn about an edge midpoint (`x ↦ −x + 2c`), so the sign is `(−1)^steps`.
pub fn fold_with_sign(mut p: [f64; 2]) -> ([f64; 2], f64) {
    let mut sign = 1.0;
    for _ in 0..64 {
        p = match p {
            [s, t] if s > 1.0 => [2.0 - s, 1.0 - t],
            [s, t] if s < 0.0 => [-s, 1.0 - t],
            [s, t] if t > 1.0 => [1.0 - s, 2.0 - t],
            [s, t] if t < 0.0 => [1.0 - s, -t],
            inside => return (inside, sign),
        };
        sign = -sign;
    }
    ([p[0].clamp(0.0, 1.0), p[1].clamp(0.0, 1.0)], sign)
}

/// The standard normal CDF `Φ(z) = ½ erfc(−z/√2)`.
fn normal_cdf(z: f64) -> f64 {
    0.5 * erfc(-z * std::f64::consts::FRAC_1_SQRT_2)
}

/// Gauss–Legendre nodes per panel of [`box_masses`].
const PANEL_NODES: usize = 6;

/// Half-width of a lobe's support in marginal σ (mass beyond: below 1e-18).
const SUPPORT_SIGMAS: f64 = 9.0;

/// The mass of the normalised 2D Gaussian `N(μ, Σ)` (`cov = [σss, σst, σts, σtt]`) in every cell
/// of the R×R grid of `[0, 1]²`, added into `out` (row-major, times `scale`).
///
/// Per column `[s0, s1]` the mass is `∫ N(s; μs, σss) [Φ((t1 − m(s))/σc) − Φ((t0 − m(s))/σc)] ds`
/// with the conditional `m(s) = μt + (σst/σss)(s − μs)` and `σc² = σtt − σst²/σss` (exact
/// in t), integrated in s by 6-point Gauss–Legendre on panels no wider than the integrand's
/// scale `min(σs, σc σss/|σst|)`, over the column's part within 9σs of μs.
pub fn box_masses(mean: &[f64], cov: &[f64], res: usize, scale: f64, out: &mut [f64]) {
    let (ss, st, tt) = (cov[0], cov[1], cov[3]);
    let (sd_s, sd_t) = (ss.sqrt(), tt.sqrt());
    let slope = st / ss;
    let sd_c = (tt - st * slope).max(tt * 1e-12).sqrt();
    let width = 1.0 / res as f64;
    let cell = |v: f64| ((v * res as f64).floor().max(0.0) as usize).min(res - 1);
    let (s_lo, s_hi) = ((mean[0] - SUPPORT_SIGMAS * sd_s).max(0.0), (mean[0] + SUPPORT_SIGMAS * sd_s).min(1.0));
    let (t_lo, t_hi) = ((mean[1] - SUPPORT_SIGMAS * sd_t).max(0.0), (mean[1] + SUPPORT_SIGMAS * sd_t).min(1.0));
    if s_lo >= s_hi || t_lo >= t_hi {
        return;
    }
    let (rows0, rows1) = (cell(t_lo), cell(t_hi));
    let scale_s = sd_s.min(if st == 0.0 { f64::INFINITY } else { sd_c / slope.abs() });
    let rule = gauss_legendre(PANEL_NODES);
    let mut cdf = vec![0.0; rows1 - rows0 + 2];
    for i in cell(s_lo)..=cell(s_hi) {
        let (a, b) = ((i as f64 * width).max(s_lo), ((i + 1) as f64 * width).min(s_hi));
        if a >= b {
            continue;
        }
        let panels = ((b - a) / scale_s).ceil().clamp(1.0, 4096.0) as usize;
        let h = (b - a) / panels as f64;
        for p in 0..panels {
            let centre = a + (p as f64 + 0.5) * h;
            for &(x, w) in &rule {
                let s = centre + 0.5 * h * x;
                let z = (s - mean[0]) / sd_s;
                let density = 0.5 * h * w * (-0.5 * z * z).exp() / (sd_s * (2.0 * PI).sqrt());
                let m = mean[1] + slope * (s - mean[0]);
                for (k, c) in cdf.iter_mut().enumerate() {
                    *c = normal_cdf(((rows0 + k) as f64 * width - m) / sd_c);
                }
                for (k, pair) in cdf.windows(2).enumerate() {
                    out[(rows0 + k) * res + i] += scale * density * (pair[1] - pair[0]);
                }
            }
        }
    }
}

/// The mass inside `[0, 1]²` of each channel of a 2D mixture, `Σ_k w_k P_k([0, 1]²)` (the
/// energy of an environment fit is `4π` times this).
pub fn mass_in_square(m: &Mixture) -> Result<Vec<f64>> {
    if m.dim() != 2 {
        return Err(GiloError::Dimension(format!("an environment mixture is 2D, this one is {}D", m.dim())));
    }
    let per_lobe: Vec<f64> = m
        .lobes()
        .collect::<Vec<_>>()
        .par_iter()
        .map(|l| {
            let mut cells = vec![0.0; 1];
            box_masses(l.mean, l.cov, 1, 1.0, &mut cells);
            cells[0]
        })
        .collect();
    let c = m.channels();
    let mut total = vec![0.0; c];
    for (l, p) in m.lobes().zip(&per_lobe) {
        for (t, w) in total.iter_mut().zip(l.weight) {
            *t += w * p;
        }
    }
    Ok(total)
}

/// The R×R texel means of a 2D mixture over `[0, 1]²` (exact cell integrals ×R², row-major,
/// per channel interleaved: RGB for an environment), as [`crate::operator::PreparedEnv`] reads.
pub fn texel_means(m: &Mixture, res: usize) -> Result<Vec<[f64; 3]>> {
    if m.dim() != 2 || m.channels() != 3 || res == 0 {
        return Err(GiloError::Dimension("an environment mixture is 2D with 3 channels, R ≥ 1".into()));
    }
    let columns = lobe_columns(&m.lobes().map(|l| (l.mean.to_vec(), l.cov.to_vec())).collect::<Vec<_>>(), res);
    let mut out = vec![[0.0; 3]; res * res];
    for (l, col) in m.lobes().zip(&columns) {
        for (o, a) in out.iter_mut().zip(col) {
            (0..3).for_each(|c| o[c] += l.weight[c] * a);
        }
    }
    Ok(out)
}

/// Each lobe's texel means at unit weight (cell mass ×R²), in parallel, in lobe order.
fn lobe_columns(lobes: &[(Vec<f64>, Vec<f64>)], res: usize) -> Vec<Vec<f64>> {
    let area = (res * res) as f64;
    lobes
        .par_iter()
        .map(|(mean, cov)| {
            let mut col = vec![0.0; res * res];
            box_masses(mean, cov, res, area, &mut col);
            col
        })
        .collect()
}

/// Texel distance between texels `a` and `b` of an R×R octahedral grid, across the folded edges:
/// the least Euclidean distance between `a`'s centre and `b`'s centre or one of its images.
pub fn fold_distance_texels(a: (usize, usize), b: (usize, usize), res: usize) -> f64 {
    let r = res as f64;
    let centre = |p: (usize, usize)| [(p.0 as f64 + 0.5) / r, (p.1 as f64 + 0.5) / r];
    let (pa, pb) = (centre(a), centre(b));
    std::iter::once(PointMap { sign: 1.0, offset: vec![0.0, 0.0] })
        .chain(octahedral_folding().maps)
        .map(|m| {
            let q = [m.sign * pb[0] + m.offset[0], m.sign * pb[1] + m.offset[1]];
            ((q[0] - pa[0]).powi(2) + (q[1] - pa[1]).powi(2)).sqrt() * r
        })
        .fold(f64::INFINITY, f64::min)
}

/// Options of [`fit_env`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnvFitOptions {
    /// Lobes N.
    pub gaussians: usize,
    /// Fit grid R.
    pub res: usize,
    /// Fitter iterations under the tone-mapped loss.
    pub iterations: usize,
    /// Further iterations under the linear L2 loss ([`refine_linear`]).
    pub linear_iterations: usize,
    /// Seed.
    pub seed: u64,
}

impl EnvFitOptions {
    /// N lobes with the default grid, iterations and seed.
    pub fn new(gaussians: usize) -> Self {
        Self {
            gaussians,
            res: DEFAULT_RES,
            iterations: DEFAULT_ITERATIONS,
            linear_iterations: DEFAULT_LINEAR_ITERATIONS,
            seed: 1,
        }
    }

    /// The fitter's configuration: `gilo fit image`'s defaults for HDR input, N lobes.
    pub fn config(&self) -> FitConfig {
        FitConfig {
            budget: Budget::Lobes(self.gaussians),
            iterations: self.iterations,
            seed: self.seed,
            tone: Tone::Log1p,
            checkpoint_every: 0,
            ..Default::default()
        }
    }
}

/// What the fit measured (all in the written provenance).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EnvFitStats {
    /// Lobes fitted (at most N: lobes the weight solve zeroes in every channel are dropped).
    pub lobes: usize,
    /// Lobes in the written mixture: the fitted ones and their images that reach the square.
    pub written_lobes: usize,
    /// Fit grid R.
    pub res: usize,
    /// The map's `∫ L dω` per channel (the equirect source, exact).
    pub energy_map: [f64; 3],
    /// The fit's `4π ∫∫_{[0,1]²} g` per channel.
    pub energy_fit: [f64; 3],
    /// `energy_fit / energy_map − 1` per channel (0 where the map is black in that channel).
    pub energy_error: [f64; 3],
    /// `‖ĝ − L‖₂ / ‖L‖₂` over the R×R texel means, all channels.
    pub rel_l2: f64,
    /// The same before the linear weight solve (the fitter's own weights).
    pub rel_l2_before_weight_solve: f64,
    /// The fitter's energy error per channel before the weight solve.
    pub energy_error_before_weight_solve: [f64; 3],
    /// The map's brightest octahedral texel (luminance), `(i, j)`.
    pub brightest_map: (usize, usize),
    /// The fit's brightest texel mean.
    pub brightest_fit: (usize, usize),
    /// Their distance in texels across the folded edges ([`fold_distance_texels`]).
    pub brightest_distance_texels: f64,
    /// Whether the brightest direction had to be pinned ([`finish_env_fit`]).
    pub pinned_brightest: bool,
}

/// A finished environment fit.
#[derive(Debug, Clone)]
pub struct EnvFit {
    /// The written mixture (module docs), with its provenance in `meta`.
    pub mixture: Mixture,
    /// Its measurements.
    pub stats: EnvFitStats,
    /// The fitted lobe (0..lobes) of every written lobe.
    pub source_lobe: Vec<usize>,
}

impl EnvFit {
    /// The provenance written with the mixture: the source map, rotation, options, seconds and
    /// every measurement, and the fold convention.
    pub fn provenance(&self, source: &str, rotation_deg: f64, options: &EnvFitOptions, seconds: f64) -> Value {
        json!({
            "tool": format!("gilo-prt {}", env!("CARGO_PKG_VERSION")),
            "operation": "prt env",
            "source": source,
            "env_rotate_deg": rotation_deg,
            "gaussians": options.gaussians,
            "iterations": options.iterations,
            "linear_iterations": options.linear_iterations,
            "seed": options.seed,
            "domain": [0.0, 0.0, 1.0, 1.0],
            "layout": "equal-area octahedral square, dω = 4π ds dt; g(s, t) = L(ω(s, t)) RGB",
            "fold": "images of edge lobes included (half-turns about the edge midpoints, diagonal shifts)",
            "seconds": seconds,
            "stats": self.stats,
            "source_lobe": self.source_lobe,
        })
    }
}

/// The octahedral fit grid of an equirect map and the fold-aware slicer over it.
pub struct EnvTarget {
    /// The R×R RGB texel means (the fit's reference).
    pub texels: Vec<[f64; 3]>,
    /// The map's `∫ L dω` per channel.
    pub energy: [f64; 3],
    /// R.
    pub res: usize,
    /// The slicer (the texel means as an image, folded edges).
    pub slicer: ImageSlicer,
}

impl EnvTarget {
    /// The target of an equirect RGB(A) map turned by `rotation_deg`, at R×R.
    pub fn new(image: &Image, rotation_deg: f64, res: usize) -> Result<Self> {
        if res < 2 {
            return Err(GiloError::InvalidArgument(format!("the fit grid must be at least 2×2, got {res}")));
        }
        let energy = EnvSampler::new(image, rotation_deg)?.integral();
        let texels = octahedral_env(image, rotation_deg, res)?;
        let data = texels.iter().flat_map(|t| t.map(|v| v as f32)).collect();
        let slicer =
            ImageSlicer::new(Image::from_data(res as u32, res as u32, 3, data)?)?.with_folding(octahedral_folding())?;
        Ok(Self { texels, energy, res, slicer })
    }
}

/// Step 2b (module docs): the fit continued from `m` for `options.linear_iterations` under the
/// linear L2 loss, calling `progress` with the iterations done (of both stages).
pub fn refine_linear(
    target: &EnvTarget,
    m: &Mixture,
    options: &EnvFitOptions,
    progress: &mut dyn FnMut(usize),
) -> Result<Mixture> {
    if options.linear_iterations == 0 {
        return Ok(m.clone());
    }
    let config = FitConfig {
        tone: Tone::Linear,
        objective: Objective::L2,
        iterations: options.linear_iterations,
        ..options.config()
    };
    let mut fitter = Fitter::from_mixture(&target.slicer, config, m, gilo_raster::render::Backend::Cpu)?;
    let stop = std::sync::atomic::AtomicBool::new(false);
    fitter.run(None, &stop, &mut |p| progress(options.iterations + p.iteration))?;
    fitter.mixture()
}

/// Fits an equirect map (module docs), calling `progress` with every iteration done.
pub fn fit_env(
    image: &Image,
    rotation_deg: f64,
    options: &EnvFitOptions,
    progress: &mut dyn FnMut(usize),
) -> Result<EnvFit> {
    let target = EnvTarget::new(image, rotation_deg, options.res)?;
    let mut fitter = Fitter::new(&target.slicer, options.config(), gilo_raster::render::Backend::Cpu)?;
    let stop = std::sync::atomic::AtomicBool::new(false);
    fitter.run(None, &stop, &mut |p| progress(p.iteration))?;
    let m = refine_linear(&target, &fitter.mixture()?, options, progress)?;
    finish_env_fit(&target, &m)
}

/// The least fraction of its lobe's mass that a fold image must bring into the square to be
/// kept in the solved and written mixture (the rasteriser's default per-lobe tolerance).
pub const IMAGE_MASS: f64 = 1e-4;

/// Each lobe of `fitted` folded into the square with its images ([`octahedral_folding`]), its
/// exact design column (texel means at unit weight), its mass inside the square, and the weights
/// solved in linear radiance under the energy (module docs, steps 3–4).
struct Solved {
    families: Vec<Mixture>,
    columns: Vec<Vec<f64>>,
    mass: Vec<f64>,
    weights: Vec<[f64; 3]>,
}

fn solve(target: &EnvTarget, fitted: &Mixture) -> Result<Solved> {
    let res = target.res;
    let spec = SliceSpec::marginal(2, &[0, 1])?.folded(octahedral_folding())?;
    let families: Vec<Mixture> = fitted
        .lobes()
        .map(|l| {
            let mut one = Mixture::new(2, 3)?;
            one.push(&[1.0; 3], &fold_into_square([l.mean[0], l.mean[1]]), l.cov)?;
            let all = slice_forward(&one, &spec)?.0;
            // Images that bring less than IMAGE_MASS of the lobe into the square are left out.
            let mut family = Mixture::new(2, 3)?;
            for (j, image) in all.lobes().enumerate() {
                let mut cell = [0.0];
                box_masses(image.mean, image.cov, 1, 1.0, &mut cell);
                if j == 0 || cell[0] >= IMAGE_MASS {
                    family.push(image.weight, image.mean, image.cov)?;
                }
            }
            Ok(family)
        })
        .collect::<Result<_>>()?;
    let members: Vec<(Vec<f64>, Vec<f64>)> =
        families.iter().flat_map(|f| f.lobes().map(|l| (l.mean.to_vec(), l.cov.to_vec()))).collect();
    let mut next = lobe_columns(&members, res).into_iter();
    let columns: Vec<Vec<f64>> = families
        .iter()
        .map(|f| {
            let mut col = vec![0.0; res * res];
            for c in next.by_ref().take(f.len()) {
                col.iter_mut().zip(c).for_each(|(a, b)| *a += b);
            }
            col
        })
        .collect();
    let n = columns.len();
    let mass: Vec<f64> = columns.iter().map(|c| c.iter().sum::<f64>() / (res * res) as f64).collect();
    let gram: Vec<f64> = (0..n * n)
        .into_par_iter()
        .map(|k| columns[k / n].iter().zip(&columns[k % n]).map(|(a, b)| a * b).sum())
        .collect();
    let usable: Vec<f64> = mass.iter().map(|&m| m.max(f64::MIN_POSITIVE)).collect();
    let mut weights = vec![[0.0; 3]; n];
    for c in 0..3 {
        let rhs: Vec<f64> =
            columns.iter().map(|col| col.iter().zip(&target.texels).map(|(a, t)| a * t[c]).sum()).collect();
        let start: Vec<f64> = fitted.lobes().map(|l| l.weight[c]).collect();
        let w = nonnegative_weights_with_mass(&gram, &rhs, &usable, target.energy[c] / (4.0 * PI), &start)?;
        (0..n).for_each(|i| weights[i][c] = w[i]);
    }
    Ok(Solved { families, columns, mass, weights })
}

/// The texel `(i, j)` of largest luminance of R×R RGB values.
fn brightest(values: &[[f64; 3]], res: usize) -> (usize, usize) {
    let k = values.iter().enumerate().fold((0, f64::NEG_INFINITY), |b, (k, &v)| {
        let l = luminance(v);
        if l > b.1 { (k, l) } else { b }
    });
    (k.0 % res, k.0 / res)
}

/// The R×R RGB texel means of solved lobes at weights `w(i)`.
fn grid(columns: &[Vec<f64>], res: usize, w: &dyn Fn(usize) -> [f64; 3]) -> Vec<[f64; 3]> {
    let mut fit = vec![[0.0; 3]; res * res];
    for (i, col) in columns.iter().enumerate() {
        let wi = w(i);
        for (o, a) in fit.iter_mut().zip(col) {
            (0..3).for_each(|c| o[c] += wi[c] * a);
        }
    }
    fit
}

/// On a plateau (a window or a lamp of even radiance) the pinned lobe may add too little to make
/// its texel the fit's brightest: then its weight is raised, in the map texel's colour, by 1.5×
/// the luminance gap to the fit's brightest texel, and every other lobe's weight is scaled per
/// channel so that the energy stays exact (which only lowers the others), a few times at most.
fn lift_peak(target: &EnvTarget, solved: &mut Solved, pin: usize, peak: (usize, usize)) {
    let res = target.res;
    let p = peak.1 * res + peak.0;
    let colour = target.texels[p].map(|v| v / luminance(target.texels[p]).max(f64::MIN_POSITIVE));
    let own = solved.columns[pin][p];
    for _ in 0..8 {
        let fit = grid(&solved.columns, res, &|i| solved.weights[i]);
        let q = brightest(&fit, res);
        if q == peak || own <= 0.0 {
            return;
        }
        let gap = luminance(fit[q.1 * res + q.0]) - luminance(fit[p]);
        let lifted: [f64; 3] = std::array::from_fn(|c| solved.weights[pin][c] + 1.5 * gap / own * colour[c]);
        let pin_energy: [f64; 3] = std::array::from_fn(|c| lifted[c] * solved.mass[pin]);
        let rest: [f64; 3] = std::array::from_fn(|c| target.energy[c] / (4.0 * PI) - pin_energy[c]);
        let others: [f64; 3] = std::array::from_fn(|c| {
            (0..solved.weights.len()).filter(|&i| i != pin).map(|i| solved.weights[i][c] * solved.mass[i]).sum()
        });
        if (0..3).any(|c| rest[c] < 0.0 || (others[c] <= 0.0 && rest[c] > 0.0)) {
            return;
        }
        for (i, w) in solved.weights.iter_mut().enumerate() {
            if i == pin {
                *w = lifted;
            } else {
                (0..3).for_each(|c| w[c] *= if others[c] > 0.0 { rest[c] / others[c] } else { 0.0 });
            }
        }
    }
}

/// Steps 3–4 of the module docs on a fitted mixture: fold the means into the square, compute the
/// exact design columns, solve the weights in linear radiance under the energy, expand the images.
///
/// **The brightest direction is pinned:** if the solved fit's brightest texel is not the map's
/// (the issue allows one texel; this keeps a margin for other ways of measuring it, such as point
/// values at the texel centres), the lobe of least energy is replaced by a compact one
/// at the map's brightest texel, with the variance of the texel's own box (`σ = 1/(√12 R)`), and
/// the weights are solved again. A sun smaller than a texel is then one lobe there, as the
/// fitter's peak seeding starts it, whatever the optimiser made of it under the tone curve.
pub fn finish_env_fit(target: &EnvTarget, fitted: &Mixture) -> Result<EnvFit> {
    let res = target.res;
    let brightest_map = brightest(&target.texels, res);
    let mut fitted = fitted.clone();
    let mut solved = solve(target, &fitted)?;
    let misses = |s: &Solved| {
        let b = brightest(&grid(&s.columns, res, &|i| s.weights[i]), res);
        b != brightest_map
    };
    let mut pinned = false;
    if misses(&solved) && !fitted.is_empty() {
        let energy = |i: usize| solved.weights[i].iter().sum::<f64>() * solved.mass[i];
        let weakest = (0..fitted.len()).min_by(|&a, &b| energy(a).total_cmp(&energy(b)).then(a.cmp(&b))).unwrap_or(0);
        let var = 1.0 / (12.0 * (res * res) as f64);
        let centre = [(brightest_map.0 as f64 + 0.5) / res as f64, (brightest_map.1 as f64 + 0.5) / res as f64];
        let (start, rest) = (target.texels[brightest_map.1 * res + brightest_map.0], fitted.clone());
        fitted = Mixture::new(2, 3)?;
        for (i, l) in rest.lobes().enumerate() {
            if i == weakest {
                fitted.push(&start.map(|v| v / (res * res) as f64), &centre, &[var, 0.0, 0.0, var])?;
            } else {
                fitted.push(l.weight, l.mean, l.cov)?;
            }
        }
        solved = solve(target, &fitted)?;
        pinned = true;
        lift_peak(target, &mut solved, weakest, brightest_map);
    }
    let Solved { families, columns, mass, weights } = solved;
    let n = columns.len();
    let before: Vec<f64> = fitted.weights().to_vec();
    let grid_stats = |w: &dyn Fn(usize) -> [f64; 3]| {
        let fit = grid(&columns, res, w);
        let (mut err, mut norm) = (0.0, 0.0);
        for (f, t) in fit.iter().zip(&target.texels) {
            for c in 0..3 {
                err += (f[c] - t[c]).powi(2);
                norm += t[c] * t[c];
            }
        }
        let energy: [f64; 3] = std::array::from_fn(|c| 4.0 * PI * (0..n).map(|i| w(i)[c] * mass[i]).sum::<f64>());
        (fit, (err / norm.max(f64::MIN_POSITIVE)).sqrt(), energy)
    };
    let relative = |e: [f64; 3]| {
        std::array::from_fn(|c| if target.energy[c] > 0.0 { e[c] / target.energy[c] - 1.0 } else { e[c] })
    };
    let (_, rel_before, energy_before) = grid_stats(&|i| std::array::from_fn(|c| before[i * 3 + c]));
    let (fit_grid, rel_l2, _) = grid_stats(&|i| weights[i]);
    let brightest_fit = brightest(&fit_grid, res);
    // The written mixture: every lobe the solve kept, with its images, at its solved weights.
    let mut out = Mixture::new(2, 3)?;
    let mut source = Vec::new();
    let mut kept = 0;
    for (i, f) in families.iter().enumerate() {
        if weights[i].iter().all(|&w| w == 0.0) {
            continue;
        }
        for l in f.lobes() {
            out.push(&weights[i], l.mean, l.cov)?;
            source.push(kept);
        }
        kept += 1;
    }
    let in_square = mass_in_square(&out)?;
    let energy_fit: [f64; 3] = std::array::from_fn(|c| 4.0 * PI * in_square[c]);
    let stats = EnvFitStats {
        lobes: kept,
        written_lobes: out.len(),
        res,
        energy_map: target.energy,
        energy_fit,
        energy_error: relative(energy_fit),
        rel_l2,
        rel_l2_before_weight_solve: rel_before,
        energy_error_before_weight_solve: relative(energy_before),
        brightest_map,
        brightest_fit,
        brightest_distance_texels: fold_distance_texels(brightest_map, brightest_fit, res),
        pinned_brightest: pinned,
    };
    Ok(EnvFit { mixture: out, stats, source_lobe: source })
}
