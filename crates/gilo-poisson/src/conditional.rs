//! The conditional solve: `K[g]` splatted lobe by kernel lobe, without forming output lobes.
//!
//! # Why
//! The closed-form apply (MATH.md §2) turns I kernel lobes and J input lobes into up to I·J
//! output lobes, and the splat of those is what bounds a solve: on the star's 3000-lobe kernel
//! with 500 input lobes, mass culling keeps 167k of them, and splatting them took 130 of the
//! solve's 166 ms at 128² and 1.04 of 1.08 s at 512². Yet every output lobe of one kernel lobe
//! lies under that lobe's x-marginal.
//!
//! # What
//! Write kernel lobe k over `(x, z)` as its x-marginal times its z-conditional:
//! `w N(x; μx, Σxx) · N(z; a(x), s²)`, with `a(x) = μz + b·(x − μx)`, `b = Σzx Σxx⁻¹` and
//! `s² = σzz − Σzx Σxx⁻¹ Σxz`. Against boundary values `g = Σ_j v_j N(z; m_j, t_j²)` (the lobes of
//! the kernel lobe's span and their copies, [`SpanValues::lobes_with_copies`]) the z integral is
//! closed:
//!
//! `u_k(x) = w N(x; μx, Σxx) · G_k(a(x))`, `G_k(a) = Σ_j v_j N(a; m_j, t_j² + s²)`,
//!
//! which is exactly the sum of lobe k's output lobes over every j (their covariance
//! `Σxx − Σxz (σzz + t_j²)⁻¹ Σzx` and mean are the conditioning of the same joint Gaussian).
//! `G_k` is one-dimensional and no narrower than the narrowest `√(t_j² + s²)` that reaches it,
//! so per solve it is tabulated over the range `a(x)` takes on the lobe's footprint, at a quarter
//! of that width, with its derivative, and read by cubic Hermite interpolation (error about
//! `h⁴ |G⁗| / 384`, under 10⁻⁴ of G's peak). Then
//! the I kernel lobes, not the pairs, are splatted: each cut off as the rasteriser cuts a lobe
//! ([`Cutoff`], τ = [`DEFAULT_TOLERANCE`]), through the solve's pixel ids ([`mask_admits`]), in
//! parallel over bands of rows and in kernel order within a pixel, so the same bits every run.
//!
//! Culling and the rasteriser's budget do not apply: no pair is dropped. The inputs of a table
//! entry are those within [`INPUT_REACH`] standard deviations of it, and a kernel lobe that no
//! input reaches is not splatted (it adds exactly 0), so a few narrow inputs splat few lobes.
//! The CPU only; the wgpu path splats pairs. Measured against culled pairs in
//! [`crate::solve::AUTO_CONDITIONAL_LOBES`] and docs/ARCHITECTURE.md.

use crate::boundary::{SpanValues, split_by_span};
use crate::domain::Domain;
use crate::faces::{FaceBands, split_by_face};
use gilo_core::{GiloError, Mixture, Result};
use gilo_image::{Frame, Image};
use gilo_raster::cutoff::{Cutoff, DEFAULT_TOLERANCE};
use gilo_raster::options::mask_admits;
use rayon::prelude::*;

/// An input lobe meets a table entry when their distance is within this many standard
/// deviations of their combined spread (the Gaussian there is 1.5e-8 of its peak).
pub const INPUT_REACH: f64 = 6.0;

/// The table step, in the narrowest combined width `√(t² + s²)` of the inputs that reach it.
const STEP_PER_SIGMA: f64 = 0.25;

/// The most entries of one lobe's table (a lobe nearly degenerate in z given x gets a coarser
/// step rather than an unbounded table).
const MAX_TABLE: usize = 1 << 14;

/// Rows per band of the parallel splat.
const BAND_ROWS: u32 = 8;

/// One kernel lobe as its x-marginal and its z-conditional (module docs).
#[derive(Debug, Clone)]
struct ConditionalLobe {
    /// Its span (boundary curve).
    span: usize,
    /// Its splat id ([`FaceBands::lobe_id`], or the plain id).
    id: u32,
    /// `w / (2π √det Σxx)`.
    peak: f64,
    /// Its x mean in continuous pixel coordinates.
    centre: [f64; 2],
    /// `Σxx⁻¹` in pixel units: `q = c0 dx² + 2 c1 dx dy + c2 dy²`.
    conic: [f64; 3],
    /// Pixel rows and columns its cutoff ellipse can touch: `[i0, i1, j0, j1]`, half-open.
    rect: [u32; 4],
    /// `a(x) = mz + bx·dx + by·dy` with `(dx, dy)` in pixels from `centre`.
    mz: f64,
    b: [f64; 2],
    /// The conditional variance `s²`.
    s2: f64,
    /// Half the range of `a` over the cutoff ellipse: `√(q_cut (σzz − s²))`.
    half_range: f64,
}

/// A lobe's `G` and `G'` at `lo + i·step`; no entries when no input reaches the lobe.
#[derive(Debug, Clone)]
struct Table {
    lo: f64,
    step: f64,
    values: Vec<[f64; 2]>,
}

impl Table {
    /// Cubic Hermite interpolation of `G` at `a` (clamped to the table's range).
    fn eval(&self, a: f64) -> f64 {
        let t = ((a - self.lo) / self.step).clamp(0.0, (self.values.len() - 1) as f64);
        let i = (t as usize).min(self.values.len() - 2);
        let u = t - i as f64;
        let ([g0, d0], [g1, d1]) = (self.values[i], self.values[i + 1]);
        let (u2, u3) = (u * u, u * u * u);
        (2.0 * u3 - 3.0 * u2 + 1.0) * g0
            + (u3 - 2.0 * u2 + u) * self.step * d0
            + (3.0 * u2 - 2.0 * u3) * g1
            + (u3 - u2) * self.step * d1
    }
}

/// One span's input lobes sorted by mean: `(mean, variance, weight)`, and the largest variance.
struct SortedInput {
    lobes: Vec<(f64, f64, f64)>,
    max_var: f64,
}

impl SortedInput {
    fn new(mut lobes: Vec<(f64, f64, f64)>) -> Self {
        lobes.sort_by(|a, b| a.0.total_cmp(&b.0));
        let max_var = lobes.iter().map(|l| l.1).fold(0.0, f64::max);
        Self { lobes, max_var }
    }

    /// The table of `G(a) = Σ v N(a; m, t² + s²)` and `G'` over `a ∈ mid ± half`, at a step
    /// of [`STEP_PER_SIGMA`] times the narrowest combined width `√(t² + s²)` among the inputs
    /// that reach it (G is no narrower than that), at least `2·half / MAX_TABLE`.
    ///
    /// Each input adds to the entries within [`INPUT_REACH`] widths of it by the Gaussian's
    /// recurrence on a uniform grid, `e_{i+1} = e_i r_i`, `r_{i+1} = r_i e^{−h²/T²}`, so one
    /// input costs two `exp` and a few products per entry.
    fn table(&self, s2: f64, mid: f64, half: f64) -> Table {
        let reach = INPUT_REACH * (self.max_var + s2).sqrt();
        let first = self.lobes.partition_point(|l| l.0 < mid - half - reach);
        let last = self.lobes.partition_point(|l| l.0 <= mid + half + reach);
        let near = &self.lobes[first..last];
        let narrowest = near.iter().map(|l| l.1).fold(f64::INFINITY, f64::min).min(self.max_var);
        let step = (STEP_PER_SIGMA * (narrowest + s2).sqrt()).max(2.0 * half / MAX_TABLE as f64);
        let lo = mid - half - step;
        let n = ((2.0 * (half + step) / step).ceil() as usize + 1).max(2);
        let mut values = vec![[0.0f64; 2]; n];
        let mut reached = false;
        for &(m, var, v) in near {
            let total = var + s2;
            let r = INPUT_REACH * total.sqrt();
            let i0 = ((m - r - lo) / step).ceil().max(0.0) as usize;
            let i1 = (((m + r - lo) / step).floor() as isize).min(n as isize - 1);
            if i1 < i0 as isize {
                continue;
            }
            reached = true;
            let d0 = lo + i0 as f64 * step - m;
            let mut e = v * (-0.5 * d0 * d0 / total).exp() / (std::f64::consts::TAU * total).sqrt();
            let mut ratio = (-(2.0 * d0 * step + step * step) / (2.0 * total)).exp();
            let decay = (-step * step / total).exp();
            for (k, entry) in values[i0..=i1 as usize].iter_mut().enumerate() {
                let d = d0 + k as f64 * step;
                entry[0] += e;
                entry[1] -= e * d / total;
                e *= ratio;
                ratio *= decay;
            }
        }
        if !reached {
            values.clear();
        }
        Table { lo, step, values }
    }
}

/// A kernel prepared for conditional solves on one domain at one size (module docs).
#[derive(Debug, Clone)]
pub struct ConditionalSplat {
    frame: Frame,
    /// Boundary spans (curves).
    spans: usize,
    lobes: Vec<ConditionalLobe>,
    /// The lobes touching each band of [`BAND_ROWS`] rows, in kernel order.
    bands: Vec<Vec<u32>>,
    pixel_ids: Vec<u32>,
    cutoff: Cutoff,
}

impl ConditionalSplat {
    /// Prepares `kernel` (2D x, 1D z, one channel) over `frame` with the solve's `pixel_ids` and
    /// face cut.
    pub fn new(
        kernel: &Mixture,
        domain: &Domain,
        frame: &Frame,
        faces: Option<&FaceBands>,
        pixel_ids: Vec<u32>,
    ) -> Result<Self> {
        if kernel.dim() != 3 || kernel.out_dim() != Some(2) || kernel.channels() != 1 {
            return Err(GiloError::Dimension("the conditional solve needs a 1-channel kernel over (x, y | z)".into()));
        }
        if pixel_ids.len() != frame.pixels() {
            return Err(GiloError::Dimension("one pixel id per pixel is required".into()));
        }
        let cutoff = Cutoff::from_tolerance(DEFAULT_TOLERANCE)?;
        let parts = split_by_span(kernel, &domain.z_spans(), 2)?;
        let mut lobes = Vec::with_capacity(kernel.len());
        for (span, part) in parts.iter().enumerate() {
            for (id, group) in split_by_face(part, faces, 2)? {
                for lobe in group.lobes() {
                    if let Some(l) = ConditionalLobe::new(span, id, lobe.weight[0], lobe.mean, lobe.cov, frame, &cutoff)
                    {
                        lobes.push(l);
                    }
                }
            }
        }
        let band_count = frame.height.div_ceil(BAND_ROWS) as usize;
        let mut bands = vec![Vec::new(); band_count];
        for (k, l) in lobes.iter().enumerate() {
            for band in &mut bands[(l.rect[2] / BAND_ROWS) as usize..l.rect[3].div_ceil(BAND_ROWS) as usize] {
                band.push(k as u32);
            }
        }
        Ok(Self { frame: *frame, spans: parts.len(), lobes, bands, pixel_ids, cutoff })
    }

    /// Kernel lobes that touch the image.
    pub fn len(&self) -> usize {
        self.lobes.len()
    }

    /// Whether no kernel lobe touches the image.
    pub fn is_empty(&self) -> bool {
        self.lobes.is_empty()
    }

    /// `K[g]` over the frame (one channel; 0 where the pixel ids admit no lobe), and the seconds
    /// spent tabulating the lobes' `G` and splatting.
    pub fn render(&self, values: &SpanValues) -> Result<(Image, (f64, f64))> {
        let start = std::time::Instant::now();
        if values.spans().len() != self.spans {
            return Err(GiloError::Dimension(format!(
                "boundary values over {} spans for a kernel prepared over {}",
                values.spans().len(),
                self.spans
            )));
        }
        let inputs: Vec<SortedInput> = (0..self.spans).map(|c| SortedInput::new(values.lobes_with_copies(c))).collect();
        let tables: Vec<Table> =
            self.lobes.par_iter().map(|l| inputs[l.span].table(l.s2, l.mz, l.half_range)).collect();
        let tabulated = std::time::Instant::now();
        let (w, h) = (self.frame.width as usize, self.frame.height as usize);
        let mut data = vec![0.0f32; w * h];
        data.par_chunks_mut(w * BAND_ROWS as usize).enumerate().for_each(|(band, rows)| {
            let j_start = band as u32 * BAND_ROWS;
            let mut acc = vec![0.0f64; rows.len()];
            for &k in &self.bands[band] {
                // A lobe no input reaches adds exactly 0.
                if !tables[k as usize].values.is_empty() {
                    self.splat_lobe(&self.lobes[k as usize], &tables[k as usize], j_start, &mut acc);
                }
            }
            for (out, v) in rows.iter_mut().zip(&acc) {
                *out = *v as f32;
            }
        });
        let image = Image { width: self.frame.width, height: self.frame.height, channels: 1, data };
        let seconds = (tabulated.duration_since(start).as_secs_f64(), tabulated.elapsed().as_secs_f64());
        let entries: usize = tables.iter().map(|t| t.values.len()).sum();
        tracing::debug!(lobes = self.lobes.len(), entries, tables = seconds.0, splat = seconds.1, "conditional solve");
        Ok((image, seconds))
    }

    /// Adds lobe `l` to the rows of `acc` (full image rows from `j_start`). Each row visits only
    /// the columns inside the cutoff ellipse, and `e^{−q/2}` follows its recurrence along the row
    /// (`q` is quadratic in the column), one `exp` per row.
    fn splat_lobe(&self, l: &ConditionalLobe, table: &Table, j_start: u32, acc: &mut [f64]) {
        let w = self.frame.width as usize;
        let rows = (acc.len() / w) as u32;
        let (j0, j1) = (l.rect[2].max(j_start), l.rect[3].min(j_start + rows));
        let [c0, c1, c2] = l.conic;
        let q_cut = self.cutoff.q_cut;
        for j in j0..j1 {
            let dy = j as f64 - l.centre[1];
            // q(dx) = c0 dx² + 2 c1 dy dx + c2 dy² ≤ q_cut.
            let (shift, disc) = (c1 * dy / c0, (c1 * c1 - c0 * c2) * dy * dy + c0 * q_cut);
            if disc < 0.0 {
                continue;
            }
            let reach = disc.sqrt() / c0;
            let first = (l.centre[0] - shift - reach).ceil().max(f64::from(l.rect[0]));
            let last = (l.centre[0] - shift + reach).floor().min(f64::from(l.rect[1]) - 1.0);
            if first > last {
                continue;
            }
            let out = &mut acc[(j - j_start) as usize * w..][..w];
            let mut dx = first - l.centre[0];
            let mut q = c0 * dx * dx + 2.0 * c1 * dx * dy + c2 * dy * dy;
            let mut gauss = l.peak * (-0.5 * q).exp();
            // q(dx + 1) − q(dx) = c0 (2 dx + 1) + 2 c1 dy, which grows by 2 c0 a column.
            let mut step = c0 * (2.0 * dx + 1.0) + 2.0 * c1 * dy;
            let (mut ratio, decay) = ((-0.5 * step).exp(), (-c0).exp());
            let (first, last) = (first as usize, last as usize);
            let ids = &self.pixel_ids[j as usize * w..][first..=last];
            for (value, &id) in out[first..=last].iter_mut().zip(ids) {
                if q < q_cut && mask_admits(id, l.id) {
                    let taper = if q > self.cutoff.q_in { self.cutoff.taper(q) } else { 1.0 };
                    *value += gauss * taper * table.eval(l.mz + l.b[0] * dx + l.b[1] * dy);
                }
                q += step;
                step += 2.0 * c0;
                gauss *= ratio;
                ratio *= decay;
                dx += 1.0;
            }
        }
    }
}

impl ConditionalLobe {
    /// Lobe `(weight, mean, cov)` of a 3D `(x, y, z)` kernel in pixel units over `frame`, or
    /// `None` when its cutoff ellipse misses the image or its weight is 0.
    fn new(
        span: usize,
        id: u32,
        weight: f64,
        mean: &[f64],
        cov: &[f64],
        frame: &Frame,
        cutoff: &Cutoff,
    ) -> Option<Self> {
        let (hx, hy) = (frame.hx, frame.hy);
        // Σxx, Σxz in pixel units (x/hx, y/hy); z stays in its own unit.
        let (sxx, sxy, syy) = (cov[0] / (hx * hx), cov[1] / (hx * hy), cov[4] / (hy * hy));
        let (sxz, syz, szz) = (cov[2] / hx, cov[5] / hy, cov[8]);
        let det = sxx * syy - sxy * sxy;
        if weight == 0.0 || det.is_nan() || det <= 0.0 {
            return None;
        }
        let conic = [syy / det, -sxy / det, sxx / det];
        // b = Σzx Σxx⁻¹ and b·Σxz = Σzx Σxx⁻¹ Σxz.
        let b = [conic[0] * sxz + conic[1] * syz, conic[1] * sxz + conic[2] * syz];
        let explained = (b[0] * sxz + b[1] * syz).clamp(0.0, szz);
        let s2 = (szz - explained).max(1e-12 * szz).max(f64::MIN_POSITIVE);
        let centre = frame.to_pixel([mean[0], mean[1]]);
        let (rx, ry) = ((cutoff.q_cut * sxx).sqrt(), (cutoff.q_cut * syy).sqrt());
        let span_of = |c: f64, r: f64, n: u32| {
            let lo = (c - r).ceil().max(0.0);
            let hi = ((c + r).floor() + 1.0).min(f64::from(n));
            (lo < hi).then_some((lo as u32, hi as u32))
        };
        let (i0, i1) = span_of(centre[0], rx, frame.width)?;
        let (j0, j1) = span_of(centre[1], ry, frame.height)?;
        let peak = weight / (std::f64::consts::TAU * det.sqrt() * (hx * hy).abs());
        Some(Self {
            span,
            id,
            peak,
            centre,
            conic,
            rect: [i0, i1, j0, j1],
            mz: mean[2],
            b,
            s2,
            half_range: (cutoff.q_cut * explained).sqrt(),
        })
    }
}
