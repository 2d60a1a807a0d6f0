//! Boundary values g(z), z ∈ [0, 1), as a 1D mixture: read from a JSON/safetensors mixture, or
//! fitted from `z,value` samples (CSV) by least squares on a fixed basis of periodic Gaussians.

use gilo_core::io::read_mixture;
use gilo_core::{GiloError, Mixture, Result, linalg};
use std::path::Path;

/// Reads boundary values: a 1D mixture file (`.json`, `.safetensors`), or a `.csv` of `z,value`
/// rows fitted with [`fit_samples`] (64 basis lobes, or fewer for few samples).
pub fn read_boundary(path: &Path) -> Result<Mixture> {
    let is_csv = path.extension().and_then(|e| e.to_str()).is_some_and(|e| e.eq_ignore_ascii_case("csv"));
    let m = if is_csv {
        let text = std::fs::read_to_string(path).map_err(|e| GiloError::Io(e).in_file(path))?;
        let samples = parse_csv(&text).map_err(|e| e.in_file(path))?;
        fit_samples(&samples, (samples.len() / 2).clamp(1, 64)).map_err(|e| e.in_file(path))?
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

/// Fits `g(z) ≈ Σ_k w_k N(z; (k+½)/K, (1/K)²)` (evaluated periodically, with copies at z ± 1) to
/// samples by ridge-regularised least squares on the normal equations (Cholesky).
pub fn fit_samples(samples: &[(f64, f64)], lobes: usize) -> Result<Mixture> {
    if lobes == 0 || samples.is_empty() {
        return Err(GiloError::InvalidArgument("need ≥ 1 lobe and ≥ 1 sample".into()));
    }
    let k = lobes;
    let (s, var) = (1.0 / k as f64, (1.0 / k as f64).powi(2));
    let basis = |j: usize, z: f64| -> f64 {
        let c = (j as f64 + 0.5) * s;
        [-1.0, 0.0, 1.0].iter().map(|sh| (-(z - c - sh).powi(2) / (2.0 * var)).exp()).sum::<f64>()
            / (2.0 * std::f64::consts::PI * var).sqrt()
    };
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
    let ridge = 1e-9 * (0..k).map(|a| ata[a * k + a]).sum::<f64>().max(1e-300) / k as f64;
    for a in 0..k {
        ata[a * k + a] += ridge;
    }
    if !linalg::cholesky_in_place(&mut ata, k) {
        return Err(GiloError::InvalidArgument("the boundary samples do not determine a fit".into()));
    }
    linalg::forward_solve_in_place(&ata, k, &mut atb);
    linalg::backward_solve_transposed_in_place(&ata, k, &mut atb);
    let mut m = Mixture::new(1, 1)?;
    for (j, w) in atb.iter().enumerate() {
        m.push(&[*w], &[(j as f64 + 0.5) * s], &[var])?;
    }
    m.meta.insert("provenance".into(), serde_json::json!({"fitted_from_samples": samples.len(), "lobes": k}));
    Ok(m)
}

/// Pairs of a kernel lobe and an input lobe whose squared z Mahalanobis distance `δ²/(σz² + s)`
/// exceeds this are negligible: their overlap `N` is below `e⁻¹⁸` of its peak.
pub const Z_OVERLAP_CUTOFF: f64 = 36.0;

/// Adds the copies at z ± 1 of g's lobes that meet some lobe of `kernel` (an `(x | z)` kernel)
/// within [`Z_OVERLAP_CUTOFF`], so a periodic boundary's lobe near z = 0 also acts near z = 1
/// (and vice versa). The reach is the kernel's too: a kernel lobe broad in z near z = 0.95 meets
/// the copy at 1.3 of an input lobe at 0.3, however narrow that lobe is.
pub fn wrap_periodic(g: &Mixture, kernel: &Mixture) -> Result<Mixture> {
    let z = kernel.dim().checked_sub(1).ok_or_else(|| GiloError::Dimension("the kernel has no z".into()))?;
    let last = kernel.dim() * kernel.dim() - 1;
    let mut out = g.clone();
    for lobe in g.lobes() {
        for shift in [-1.0, 1.0] {
            let m = lobe.mean[0] + shift;
            let meets =
                kernel.lobes().any(|k| (m - k.mean[z]).powi(2) <= Z_OVERLAP_CUTOFF * (k.cov[last] + lobe.cov[0]));
            if meets {
                out.push(lobe.weight, &[m], lobe.cov)?;
            }
        }
    }
    Ok(out)
}

/// Evaluates `g` at `z` with the periodic copies (for references and error figures).
pub fn eval_periodic(g: &Mixture, z: f64) -> Result<f64> {
    let mut total = 0.0;
    for shift in [-1.0, 0.0, 1.0] {
        total += g.eval(&[z + shift])?[0];
    }
    Ok(total)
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
