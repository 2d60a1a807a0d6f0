//! Boundary values g(z), z ∈ [0, 1), as a 1D mixture: read from a JSON/safetensors mixture, or
//! fitted from `z,value` samples (CSV) by least squares on a fixed basis of Gaussians per curve
//! (periodic on closed curves), and read span by span ([`SpanValues`]).

use crate::domain::{ZSpan, span_of};
use gilo_core::io::read_mixture;
use gilo_core::{GiloError, Mixture, Result, linalg};
use std::path::Path;

/// Reads boundary values: a 1D mixture file (`.json`, `.safetensors`), or a `.csv` of `z,value`
/// rows fitted on `spans` with as many basis lobes as the samples need ([`fit_samples_adaptive`]).
pub fn read_boundary(path: &Path, spans: &[ZSpan]) -> Result<Mixture> {
    let is_csv = path.extension().and_then(|e| e.to_str()).is_some_and(|e| e.eq_ignore_ascii_case("csv"));
    let m = if is_csv {
        let text = std::fs::read_to_string(path).map_err(|e| GiloError::Io(e).in_file(path))?;
        let samples = parse_csv(&text).map_err(|e| e.in_file(path))?;
        fit_samples_adaptive(&samples, spans).map_err(|e| e.in_file(path))?
    } else {
        read_mixture(path)?
    };
    if m.dim() != 1 {
        return Err(
            GiloError::Dimension(format!("boundary values must be a 1D mixture, got dim {}", m.dim())).in_file(path)
        );
    }
    Ok(m)
}

fn parse_csv(text: &str) -> Result<Vec<(f64, f64)>> {
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') || (n == 0 && line.chars().any(|c| c.is_ascii_alphabetic())) {
            continue;
        }
        let bad = || GiloError::Format(format!("line {}: expected \"z,value\", found \"{line}\"", n + 1));
        let (z, v) = line.split_once(',').ok_or_else(bad)?;
        let (z, v): (f64, f64) = (z.trim().parse().map_err(|_| bad())?, v.trim().parse().map_err(|_| bad())?);
        if !(z.is_finite() && v.is_finite()) {
            return Err(bad());
        }
        out.push((z, v));
    }
    if out.is_empty() {
        return Err(GiloError::Format("no samples".into()));
    }
    Ok(out)
}

/// Fits `g` span by span: on span `c` (of length `p_c`) with `n_c` samples (`z` taken modulo 1),
/// `K_c = min(max(1, round(lobes·p_c)), max(1, n_c/2))` lobes `N(z; lo + (j+½)h, h²)`, `h = p_c/K_c`,
/// by ridge-regularised least squares on the normal equations (Cholesky). On a closed span the
/// basis is evaluated with its copies at `z ± p_c`, as [`SpanValues`] evaluates it; no basis
/// lobe reaches another span. Every span needs a sample.
pub fn fit_samples(samples: &[(f64, f64)], spans: &[ZSpan], lobes: usize) -> Result<Mixture> {
    if lobes == 0 || samples.is_empty() || spans.is_empty() {
        return Err(GiloError::InvalidArgument("need ≥ 1 lobe, ≥ 1 sample and ≥ 1 span".into()));
    }
    let mut m = Mixture::new(1, 1)?;
    for (c, span) in spans.iter().enumerate() {
        let own: Vec<(f64, f64)> =
            samples.iter().filter(|(z, _)| span_of(spans, *z) == c).map(|&(z, v)| (z.rem_euclid(1.0), v)).collect();
        if own.is_empty() {
            return Err(GiloError::InvalidArgument(format!(
                "no boundary sample on curve {c} (z in [{}, {}))",
                span.lo, span.hi
            )));
        }
        let k = ((lobes as f64 * span.period()).round() as usize).max(1).min((own.len() / 2).max(1));
        let h = span.period() / k as f64;
        let centre = |j: usize| span.lo + (j as f64 + 0.5) * h;
        let shifts = span.shifts();
        let basis = |j: usize, z: f64| -> f64 {
            shifts.iter().map(|sh| (-(z - centre(j) - sh).powi(2) / (2.0 * h * h)).exp()).sum::<f64>()
                / (std::f64::consts::TAU * h * h).sqrt()
        };
        let weights = least_squares(&own, k, basis)?;
        for (j, w) in weights.iter().enumerate() {
            m.push(&[*w], &[centre(j)], &[h * h])?;
        }
    }
    m.meta.insert("provenance".into(), serde_json::json!({"fitted_from_samples": samples.len(), "lobes": m.len()}));
    Ok(m)
}

/// Relative RMS residual on the samples at which [`fit_samples_adaptive`] stops refining.
pub const SAMPLE_FIT_TOLERANCE: f64 = 1e-4;

/// Most basis lobes per unit of z that [`fit_samples_adaptive`] tries.
pub const MAX_SAMPLE_LOBES: usize = 1024;

/// [`fit_samples`] with as many basis lobes as the samples need: 64 lobes per unit of z (fewer
/// for fewer than 128 samples), doubled while the relative RMS residual on the samples exceeds [`SAMPLE_FIT_TOLERANCE`]
/// and the basis stays overdetermined (at most half as many lobes as samples, and at most
/// [`MAX_SAMPLE_LOBES`]). A boundary whose values vary along a long, winding curve (the arms
/// of a star) needs more lobes than a disk; a fixed 64 left 7.4% of error in the star's
/// interior for x² − y², against 3.0% with 256.
pub fn fit_samples_adaptive(samples: &[(f64, f64)], spans: &[ZSpan]) -> Result<Mixture> {
    let limit = (samples.len() / 2).clamp(1, MAX_SAMPLE_LOBES);
    let scale = (samples.iter().map(|(_, v)| v * v).sum::<f64>() / samples.len().max(1) as f64).sqrt();
    let mut lobes = 64.min(limit);
    loop {
        let m = fit_samples(samples, spans, lobes)?;
        let values = SpanValues::new(&m, spans)?;
        let residual =
            (samples.iter().map(|&(z, v)| (values.eval(z) - v).powi(2)).sum::<f64>() / samples.len() as f64).sqrt();
        if residual <= SAMPLE_FIT_TOLERANCE * scale.max(f64::MIN_POSITIVE) || lobes >= limit {
            return Ok(m);
        }
        lobes = (2 * lobes).min(limit);
    }
}

/// The weights `w` minimising `Σ (Σ_j w_j basis(j, z) − v)²` over the samples, ridge 10⁻⁹ of
/// the mean diagonal.
fn least_squares(samples: &[(f64, f64)], k: usize, basis: impl Fn(usize, f64) -> f64) -> Result<Vec<f64>> {
    let mut ata = vec![0.0; k * k];
    let mut atb = vec![0.0; k];
    for &(z, v) in samples {
        let row: Vec<f64> = (0..k).map(|j| basis(j, z)).collect();
        for a in 0..k {
            atb[a] += row[a] * v;
            for b in 0..k {
                ata[a * k + b] += row[a] * row[b];
            }
        }
    }
    if !linalg::ridge_solve_in_place(&mut ata, k, &mut atb, 1e-9) {
        return Err(GiloError::InvalidArgument("the boundary samples do not determine a fit".into()));
    }
    Ok(atb)
}

/// Pairs of a kernel lobe and an input lobe whose squared z Mahalanobis distance `δ²/(σz² + s)`
/// exceeds this are negligible: their overlap `N` is below `e⁻¹⁸` of its peak.
pub const Z_OVERLAP_CUTOFF: f64 = 36.0;

/// The lobes of `m` split by the span of their mean along `axis` (taken modulo 1, and stored so
/// reduced): part `c` holds the lobes of span `c`, with `m`'s `out_dim`.
pub fn split_by_span(m: &Mixture, spans: &[ZSpan], axis: usize) -> Result<Vec<Mixture>> {
    let mut parts = Vec::with_capacity(spans.len());
    for _ in spans {
        let mut part = Mixture::new(m.dim(), m.channels())?;
        part.set_out_dim(m.out_dim())?;
        parts.push(part);
    }
    let mut mean = vec![0.0; m.dim()];
    for lobe in m.lobes() {
        mean.copy_from_slice(lobe.mean);
        mean[axis] = mean[axis].rem_euclid(1.0);
        parts[span_of(spans, mean[axis])].push(lobe.weight, &mean, lobe.cov)?;
    }
    Ok(parts)
}

/// Boundary values split by span, the one way `g` is read everywhere (the solve, the inverse
/// solve, Walk on Spheres, references and error figures): at `z` in span `c`, the lobes of span
/// `c` (by their mean, see [`split_by_span`]) with, on a closed span, their copies at `z ± p_c`.
/// No lobe acts on another span.
#[derive(Debug, Clone)]
pub struct SpanValues {
    spans: Vec<ZSpan>,
    parts: Vec<Mixture>,
}

impl SpanValues {
    /// Splits the 1D mixture `g` over `spans` (a domain's [`Domain::z_spans`](crate::Domain::z_spans)).
    pub fn new(g: &Mixture, spans: &[ZSpan]) -> Result<Self> {
        if g.dim() != 1 || g.channels() != 1 {
            return Err(GiloError::Dimension("boundary values must be a 1-channel 1D mixture".into()));
        }
        Ok(Self { spans: spans.to_vec(), parts: split_by_span(g, spans, 0)? })
    }

    /// `g(z)`: the lobes of `z`'s span and their copies (type docs).
    pub fn eval(&self, z: f64) -> f64 {
        let c = span_of(&self.spans, z);
        let z = z.rem_euclid(1.0);
        let mut total = 0.0;
        for sh in self.spans[c].shifts() {
            for lobe in self.parts[c].lobes() {
                let var = lobe.cov[0];
                total += lobe.weight[0] * (-(z - lobe.mean[0] - sh).powi(2) / (2.0 * var)).exp()
                    / (std::f64::consts::TAU * var).sqrt();
            }
        }
        total
    }

    /// The same values read fast at many points ([`BinnedValues`]).
    pub fn binned(&self) -> BinnedValues {
        BinnedValues::new(self)
    }

    /// The input of span `c` for the kernel lobes `kernel` of that span (an `(x | z)` kernel,
    /// z last): its lobes and, on a closed span, the copies at `z ± p_c` that meet some lobe of
    /// `kernel` within [`Z_OVERLAP_CUTOFF`] (the reach is the kernel's too: a kernel lobe broad
    /// in z meets a far copy of a narrow input lobe).
    pub fn input_for(&self, c: usize, kernel: &Mixture) -> Result<Mixture> {
        let z = kernel.dim().checked_sub(1).ok_or_else(|| GiloError::Dimension("the kernel has no z".into()))?;
        let last = kernel.dim() * kernel.dim() - 1;
        let part = &self.parts[c];
        let mut out = part.clone();
        let shifts = self.spans[c].shifts();
        for lobe in part.lobes() {
            for &sh in &shifts[1..] {
                let m = lobe.mean[0] + sh;
                let meets =
                    kernel.lobes().any(|k| (m - k.mean[z]).powi(2) <= Z_OVERLAP_CUTOFF * (k.cov[last] + lobe.cov[0]));
                if meets {
                    out.push(lobe.weight, &[m], lobe.cov)?;
                }
            }
        }
        Ok(out)
    }

    /// The lobes of span `c` and all their copies at `z ± p_c`, as `(mean, variance, weight)`:
    /// what [`SpanValues::input_for`] picks from.
    pub fn lobes_with_copies(&self, c: usize) -> Vec<(f64, f64, f64)> {
        let shifts = self.spans[c].shifts();
        self.parts[c]
            .lobes()
            .flat_map(|l| shifts.iter().map(move |sh| (l.mean[0] + sh, l.cov[0], l.weight[0])))
            .collect()
    }

    /// The spans.
    pub fn spans(&self) -> &[ZSpan] {
        &self.spans
    }
}

/// A 1-channel 1D mixture from `(weight, mean, standard deviation)` triples.
pub fn lobes_1d(spec: &[(f64, f64, f64)]) -> Result<Mixture> {
    let mut g = Mixture::new(1, 1)?;
    for &(w, m, s) in spec {
        g.push(&[w], &[m], &[s * s])?;
    }
    Ok(g)
}

/// The held-out boundary values for accuracy figures (never used in fitting): a wide
/// lobe, a narrow spike, and a sum of several of both signs, one across the wrap at z = 0.
pub fn held_out_cases() -> Result<Vec<(&'static str, Mixture)>> {
    Ok(vec![
        ("wide lobe", lobes_1d(&[(1.0, 0.3, 0.1)])?),
        ("narrow spike", lobes_1d(&[(0.2, 0.7, 0.02)])?),
        ("sum of several", lobes_1d(&[(0.5, 0.1, 0.05), (-0.3, 0.45, 0.08), (0.8, 0.8, 0.04), (0.2, 0.98, 0.03)])?),
    ])
}

/// On a domain with slits, one more held-out case per slit: opposite values on its two faces
/// (+0.5 and −0.5 lobes, σ a sixth of a face, at the middle of each face), so u jumps across it.
pub fn slit_face_cases(domain: &crate::domain::Domain) -> Result<Vec<(&'static str, Mixture)>> {
    let spans = domain.z_spans();
    domain
        .curves()
        .iter()
        .zip(&spans)
        .filter(|(curve, _)| !curve.closed)
        .map(|(_, span)| {
            let face = 0.5 * span.period();
            let spec = [(0.5, span.lo + 0.5 * face, face / 6.0), (-0.5, span.lo + 1.5 * face, face / 6.0)];
            Ok(("opposite slit faces", lobes_1d(&spec)?))
        })
        .collect()
}

/// Narrow spikes (weight 0.3, σ = 0.025) at the four axes and across the wrap, also never used in
/// fitting: on the disk the axes are where a grid's pixel centres come closest to the boundary,
/// and so where a kernel fitted on that grid errs most.
pub fn spike_cases() -> Result<Vec<(&'static str, Mixture)>> {
    [
        ("spike at 0", 0.0),
        ("spike at 0.25", 0.25),
        ("spike at 0.5", 0.5),
        ("spike at 0.75", 0.75),
        ("wrap-around spike", 0.995),
    ]
    .into_iter()
    .map(|(name, z)| Ok((name, lobes_1d(&[(0.3, z, 0.025)])?)))
    .collect()
}

/// Narrower spikes (weight 0.05, σ = 0.012 and 0.006, between the axes and on one), never used
/// in fitting: the boundary values a coarse reference (few z bins or walks) resolves worst.
pub fn narrow_spike_cases() -> Result<Vec<(&'static str, Mixture)>> {
    [("σ 0.012 spike at 0.1", 0.1, 0.012), ("σ 0.006 spike at 0.1", 0.1, 0.006), ("σ 0.006 spike at 0.5", 0.5, 0.006)]
        .into_iter()
        .map(|(name, z, s)| Ok((name, lobes_1d(&[(0.05, z, s)])?)))
        .collect()
}

/// The most bins [`BinnedValues`] lays over `[0, 1)`.
const MAX_VALUE_BINS: usize = 4096;

/// A lobe of g is read within this many σ of its mean: beyond, its density is below
/// `e^{−18} ≈ 1.5·10⁻⁸` of its peak.
const VALUE_REACH_SIGMAS: f64 = 6.0;

/// One lobe (or copy) of g as [`BinnedValues`] reads it: `scale · exp(−(z − mean)² · inv_two_var)`.
#[derive(Debug, Clone, Copy, Default)]
struct BinnedLobe {
    span: u32,
    mean: f64,
    inv_two_var: f64,
    scale: f64,
}

/// [`SpanValues`] for many reads: each lobe and copy is listed in the z bins its 6σ reach
/// overlaps within its span, so a read sums only the lobes that reach it. It agrees with
/// [`SpanValues::eval`] to `1.5·10⁻⁸` of the peak of each lobe left out. The boundary layer reads
/// g once per layer pixel (48,000 reads for a 1024² solve of the star), where the full sum over a
/// 500-lobe g and its copies costs more than the layer's interpolation.
///
/// A bin is as wide as the narrowest lobe's reach (at most [`MAX_VALUE_BINS`] bins): narrower
/// bins would not shorten a read, which sums every lobe reaching it, but would list each lobe in
/// more of them. The lists are held flat (`starts[b]..starts[b + 1]` in `lobes`).
#[derive(Debug, Clone)]
pub struct BinnedValues {
    spans: Vec<ZSpan>,
    starts: Vec<usize>,
    lobes: Vec<BinnedLobe>,
}

impl BinnedValues {
    fn new(values: &SpanValues) -> Self {
        // Every lobe and copy that reaches its span, with the z range it reaches.
        let mut reached = Vec::new();
        for (c, (span, part)) in values.spans.iter().zip(&values.parts).enumerate() {
            for sh in span.shifts() {
                for lobe in part.lobes() {
                    let var = lobe.cov[0];
                    let mean = lobe.mean[0] + sh;
                    let reach = VALUE_REACH_SIGMAS * var.sqrt();
                    let (lo, hi) = ((mean - reach).max(span.lo), (mean + reach).min(span.hi));
                    if lo < hi {
                        let scale = lobe.weight[0] / (std::f64::consts::TAU * var).sqrt();
                        reached.push((
                            lo,
                            hi,
                            reach,
                            BinnedLobe { span: c as u32, mean, inv_two_var: 0.5 / var, scale },
                        ));
                    }
                }
            }
        }
        let narrowest = reached.iter().map(|r| r.2).fold(f64::INFINITY, f64::min);
        let bins = (1.0 / narrowest).ceil().clamp(1.0, MAX_VALUE_BINS as f64) as usize;
        let n = bins as f64;
        let range = |lo: f64, hi: f64| {
            let b0 = ((lo * n).floor() as usize).min(bins - 1);
            (b0, ((hi * n).ceil() as usize).clamp(b0 + 1, bins))
        };
        // Counted, then filled: one flat list.
        let mut starts = vec![0usize; bins + 1];
        for &(lo, hi, _, _) in &reached {
            let (b0, b1) = range(lo, hi);
            for count in &mut starts[b0 + 1..=b1] {
                *count += 1;
            }
        }
        for b in 0..bins {
            starts[b + 1] += starts[b];
        }
        let mut fill = starts.clone();
        let mut lobes = vec![BinnedLobe::default(); starts[bins]];
        for &(lo, hi, _, lobe) in &reached {
            let (b0, b1) = range(lo, hi);
            for slot in &mut fill[b0..b1] {
                lobes[*slot] = lobe;
                *slot += 1;
            }
        }
        Self { spans: values.spans.clone(), starts, lobes }
    }

    /// `g(z)` from the lobes that reach `z` (type docs).
    pub fn eval(&self, z: f64) -> f64 {
        let c = span_of(&self.spans, z) as u32;
        let z = z.rem_euclid(1.0);
        let bins = self.starts.len() - 1;
        let bin = ((z * bins as f64) as usize).min(bins - 1);
        self.lobes[self.starts[bin]..self.starts[bin + 1]]
            .iter()
            .filter(|l| l.span == c)
            .map(|l| l.scale * (-(z - l.mean).powi(2) * l.inv_two_var).exp())
            .sum()
    }
}
