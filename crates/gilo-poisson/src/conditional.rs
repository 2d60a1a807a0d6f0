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
//!
//! # Which is cheaper
//! Per kernel lobe, the conditional solve splats the whole x-marginal once if any input reaches
//! it; the pairs splat one output lobe per kept pair, each the marginal's footprint shrunk by the
//! input's conditioning. So narrow inputs favour the pairs when the conditional's per-pixel work
//! (a table read in f64) outweighs the pairs' count, and many or wide inputs favour the
//! conditional solve. [`ConditionalSplat::work`] counts both without solving ([`SplatWork`]),
//! and [`SolveMethod::Auto`](crate::solve::SolveMethod::Auto) takes the cheaper below
//! [`AUTO_CONDITIONAL_LOBES`](crate::solve::AUTO_CONDITIONAL_LOBES) input lobes.

use crate::boundary::{SpanValues, Z_OVERLAP_CUTOFF, split_by_span};
use crate::domain::Domain;
use crate::faces::{FaceBands, split_by_face};
use gilo_core::{CullPolicy, GiloError, Mixture, Result};
use gilo_image::{Frame, Image};
use gilo_raster::cutoff::{Cutoff, DEFAULT_TOLERANCE};
use gilo_raster::options::mask_admits;
use rayon::prelude::*;
use std::f64::consts::TAU;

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
    /// Its weight `w` and z variance `σzz` (for the cost model, [`SplatWork`]).
    weight: f64,
    szz: f64,
    /// The pixels its cutoff ellipse covers (within its clipped rectangle).
    pixels: f64,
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
        let layout = self.layout(s2, mid, half);
        let (lo, step, n) = (layout.lo, layout.step, layout.len);
        let mut values = vec![[0.0f64; 2]; n];
        let mut reached = false;
        for &(m, var, v) in layout.near {
            let total = var + s2;
            let Some((i0, i1)) = layout.entries_of(m, total) else {
                continue;
            };
            reached = true;
            let d0 = lo + i0 as f64 * step - m;
            let mut e = v * (-0.5 * d0 * d0 / total).exp() / (std::f64::consts::TAU * total).sqrt();
            let mut ratio = (-(2.0 * d0 * step + step * step) / (2.0 * total)).exp();
            let decay = (-step * step / total).exp();
            for (k, entry) in values[i0..=i1].iter_mut().enumerate() {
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

    /// The grid of [`SortedInput::table`] over `a ∈ mid ± half` and the inputs near it.
    fn layout(&self, s2: f64, mid: f64, half: f64) -> TableLayout<'_> {
        let reach = INPUT_REACH * (self.max_var + s2).sqrt();
        let first = self.lobes.partition_point(|l| l.0 < mid - half - reach);
        let last = self.lobes.partition_point(|l| l.0 <= mid + half + reach);
        let near = &self.lobes[first..last];
        let narrowest = near.iter().map(|l| l.1).fold(f64::INFINITY, f64::min).min(self.max_var);
        let step = (STEP_PER_SIGMA * (narrowest + s2).sqrt()).max(2.0 * half / MAX_TABLE as f64);
        let len = ((2.0 * (half + step) / step).ceil() as usize + 1).max(2);
        TableLayout { near, lo: mid - half - step, step, len }
    }
}

/// Where a table's entries lie, and the inputs that may reach them.
struct TableLayout<'a> {
    near: &'a [(f64, f64, f64)],
    lo: f64,
    step: f64,
    len: usize,
}

impl TableLayout<'_> {
    /// The first and last entry within [`INPUT_REACH`] widths `√total` of an input at `m`.
    fn entries_of(&self, m: f64, total: f64) -> Option<(usize, usize)> {
        let r = INPUT_REACH * total.sqrt();
        let i0 = ((m - r - self.lo) / self.step).ceil().max(0.0) as usize;
        let i1 = (((m + r - self.lo) / self.step).floor() as isize).min(self.len as isize - 1);
        (i1 >= i0 as isize).then_some((i0, i1 as usize))
    }
}

/// What one solve splats by each method, counted by [`ConditionalSplat::work`] without solving:
/// the cost model behind [`SolveMethod::Auto`](crate::solve::SolveMethod::Auto)
/// ([`SplatWork::conditional_is_cheaper`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SplatWork {
    /// (kernel lobe, input lobe) pairs the apply evaluates.
    pub pairs_evaluated: f64,
    /// Output lobes the pairs splat (the kept pairs).
    pub pair_lobes: f64,
    /// Pixels those output lobes' cutoff ellipses cover: per pair, the kernel lobe's x-marginal
    /// footprint times `√((s² + t²)/(σzz + t²))`, the area ratio of the output covariance
    /// `Σxx − Σxz Σzx/(σzz + t²)` to `Σxx`.
    pub pair_pixels: f64,
    /// Kernel lobes some input reaches, which the conditional solve splats whole.
    pub conditional_lobes: f64,
    /// Pixels their x-marginals' cutoff ellipses cover.
    pub conditional_pixels: f64,
    /// Table entries written, summed over the inputs that write them.
    pub table_entries: f64,
}

/// The cost model's prices, in one pixel of a pair's splat (1.44 ns on the CPU path here): a
/// kept pair (its output lobe's apply, binning and setup), an evaluated pair (the apply's test of
/// it), a pixel of the conditional splat (its table read, taper and mask test, in f64), a table
/// entry, and a kernel lobe of the conditional solve. Fitted by relative least squares to 108
/// solves of the shipped star and octopus (3000 lobes each; 1, 4, 10 and 31 input lobes of
/// widths 0.004 to 0.1; 128², 256² and 512²; pairs unculled and at mass 1e-6; two runs on the
/// 2-core CPU): 1.44 ns a pair pixel, 0.66 µs a kept and 0.11 µs an evaluated pair, 6.0 ns a
/// conditional pixel, 0.15 ns an entry and 1.36 µs a lobe. With them the model picked the faster
/// method in 102 of the 108 solves; the misses cost 1.07–1.72×, all on solves under 30 ms.
const PAIR_KEPT: f64 = 456.0;
const PAIR_EVALUATED: f64 = 77.0;
const CONDITIONAL_PIXEL: f64 = 4.2;
const TABLE_ENTRY: f64 = 0.11;
const CONDITIONAL_LOBE: f64 = 948.0;

impl SplatWork {
    /// The pairs' estimated cost, in pair pixels (the prices above).
    pub fn pairs_cost(&self) -> f64 {
        self.pair_pixels + PAIR_KEPT * self.pair_lobes + PAIR_EVALUATED * self.pairs_evaluated
    }

    /// The conditional solve's estimated cost, in pair pixels (the prices above).
    pub fn conditional_cost(&self) -> f64 {
        CONDITIONAL_PIXEL * self.conditional_pixels
            + TABLE_ENTRY * self.table_entries
            + CONDITIONAL_LOBE * self.conditional_lobes
    }

    /// Whether the conditional solve is estimated cheaper than the pairs.
    pub fn conditional_is_cheaper(&self) -> bool {
        self.conditional_cost() < self.pairs_cost()
    }
}

/// A kernel prepared for conditional solves on one domain at one size (module docs).
#[derive(Debug, Clone)]
pub struct ConditionalSplat {
    frame: Frame,
    /// Boundary spans (curves).
    spans: usize,
    lobes: Vec<ConditionalLobe>,
    /// Kernel lobes whose cutoff ellipse misses the image, as `(span, μz, σzz, w)`: the pairs
    /// still form their output lobes, which splat nothing ([`ConditionalSplat::work`]).
    off_image: Vec<(usize, f64, f64, f64)>,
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
        let (mut lobes, mut off_image) = (Vec::with_capacity(kernel.len()), Vec::new());
        for (span, part) in parts.iter().enumerate() {
            for (id, group) in split_by_face(part, faces, 2)? {
                for lobe in group.lobes() {
                    match ConditionalLobe::new(span, id, lobe.weight[0], lobe.mean, lobe.cov, frame, &cutoff) {
                        Some(l) => lobes.push(l),
                        None => off_image.push((span, lobe.mean[2], lobe.cov[8], lobe.weight[0])),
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
        Ok(Self { frame: *frame, spans: parts.len(), lobes, off_image, bands, pixel_ids, cutoff })
    }

    /// Kernel lobes that touch the image.
    pub fn len(&self) -> usize {
        self.lobes.len()
    }

    /// Whether no kernel lobe touches the image.
    pub fn is_empty(&self) -> bool {
        self.lobes.is_empty()
    }

    /// What solving `values` would splat by each method (the cost model of
    /// [`SolveMethod::Auto`](crate::solve::SolveMethod::Auto), [`SplatWork`]), under the pairs'
    /// culling `policy`. Costs `O(I·J)` products for I kernel lobes and J input lobes.
    pub fn work(&self, values: &SpanValues, policy: &CullPolicy) -> Result<SplatWork> {
        self.check_spans(values)?;
        let spans = values.spans();
        let inputs: Vec<SortedInput> = (0..self.spans).map(|c| SortedInput::new(values.lobes_with_copies(c))).collect();
        // Every kernel lobe as `(span, μz, σzz, w, s², pixels)`; those off the image splat nothing.
        let sides: Vec<(usize, f64, f64, f64, f64, f64)> = self
            .lobes
            .iter()
            .map(|l| (l.span, l.mz, l.szz, l.weight, l.s2, l.pixels))
            .chain(self.off_image.iter().map(|&(span, mz, szz, w)| (span, mz, szz, w, szz, 0.0)))
            .collect();
        // A copy across a closed span's ends is paired only where it meets some kernel lobe of
        // the span ([`SpanValues::input_for`]); the span's own lobes always are.
        let formed: Vec<Vec<bool>> = inputs
            .iter()
            .enumerate()
            .map(|(c, input)| {
                let span = &spans[c];
                let formed = |&(m, var, _): &(f64, f64, f64)| {
                    (span.lo..span.hi).contains(&m)
                        || sides.iter().any(|k| k.0 == c && (m - k.1).powi(2) <= Z_OVERLAP_CUTOFF * (k.2 + var))
                };
                input.lobes.iter().map(formed).collect()
            })
            .collect();
        let mut work = SplatWork::default();
        for l in &self.lobes {
            // The conditional solve: the lobe's table, and its splat when some input reaches it.
            let layout = inputs[l.span].layout(l.s2, l.mz, l.half_range);
            let entries: usize = layout
                .near
                .iter()
                .filter_map(|&(m, var, _)| layout.entries_of(m, var + l.s2))
                .map(|(i0, i1)| i1 + 1 - i0)
                .sum();
            if entries > 0 {
                work.conditional_lobes += 1.0;
                work.conditional_pixels += l.pixels;
                work.table_entries += entries as f64;
            }
        }
        // The pairs: one output lobe per kept pair, its footprint the lobe's x-marginal's
        // shrunk by the input's conditioning, √((s² + t²)/(σzz + t²)) in area.
        for &(span, mz, szz, weight, s2, pixels) in &sides {
            let input = inputs[span].lobes.iter().zip(&formed[span]).filter(|(_, formed)| **formed);
            for (&(m, var, v), _) in input {
                let total = szz + var;
                let d2 = (m - mz).powi(2);
                // The apply's tests: the K-σ intervals overlap, and the pair's mass exceeds ε.
                let boxes_overlap = policy.sigma_k.is_none_or(|k| d2.sqrt() <= k * (szz.sqrt() + var.sqrt()));
                let mass = (weight * v).abs() * (-0.5 * d2 / total).exp() / (TAU * total).sqrt();
                work.pairs_evaluated += 1.0;
                if boxes_overlap && policy.mass_eps.is_none_or(|eps| mass > eps) {
                    work.pair_lobes += 1.0;
                    work.pair_pixels += pixels * ((s2 + var) / total).sqrt();
                }
            }
        }
        Ok(work)
    }

    /// Rejects boundary values over another number of spans than the kernel's.
    fn check_spans(&self, values: &SpanValues) -> Result<()> {
        if values.spans().len() != self.spans {
            return Err(GiloError::Dimension(format!(
                "boundary values over {} spans for a kernel prepared over {}",
                values.spans().len(),
                self.spans
            )));
        }
        Ok(())
    }

    /// `K[g]` over the frame (one channel; 0 where the pixel ids admit no lobe), and the seconds
    /// spent tabulating the lobes' `G` and splatting.
    pub fn render(&self, values: &SpanValues) -> Result<(Image, (f64, f64))> {
        let start = std::time::Instant::now();
        self.check_spans(values)?;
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
            weight,
            szz,
            pixels: (std::f64::consts::PI * cutoff.q_cut * det.sqrt()).min(f64::from((i1 - i0) * (j1 - j0))),
        })
    }
}
