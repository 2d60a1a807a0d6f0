//! Accuracy on unseen boundary values, WoS speed against error, and the disk's narrow spikes.

use super::{DomainRun, pct};
use crate::boundary::{SpanValues, held_out_cases, slit_face_cases, spike_cases};
use crate::solve::SolveSettings;
use crate::{WosOptions, disk, wos};
use gilo_core::{GiloError, Result};
use gilo_image::{Image, metrics};
use gilo_raster::render::Backend;
use gilo_report::plot::{Series, speed_against_error};
use gilo_report::{HtmlPage, median_seconds};
use serde::Serialize;
use serde_json::{Value, json};

/// One WoS run of the speed-against-error sweep.
#[derive(Debug, Clone, Serialize)]
pub struct WosPoint {
    /// Walks per pixel.
    pub walks: u32,
    /// Wall time, seconds.
    pub seconds: f64,
    /// Relative L2 against the reference.
    pub rel_l2: f64,
}

/// The accuracy of one unseen boundary condition, and what WoS needs to match it.
#[derive(Debug, Clone, Serialize)]
pub struct CaseResult {
    /// Case name.
    pub case: String,
    /// Side of the image, pixels.
    pub size: u32,
    /// Our relative L2 against the reference.
    pub rel_l2: f64,
    /// The same without the boundary layer ([`crate::layer`]).
    pub rel_l2_without_layer: f64,
    /// The reference's own relative noise (0 for the closed form).
    pub reference_noise: f64,
    /// Time of the reference, seconds (on WoS, of the one run for every case at this size).
    pub reference_seconds: f64,
    /// Our solve time (median of 5), seconds, by a solver made once per size.
    pub solve_seconds: f64,
    /// Seconds to make that solver (its interior, unit response `K[1]` and boundary layer), once
    /// for every case.
    pub setup_seconds: f64,
    /// How our solve evaluated `K[g]` ([`crate::solve::SolveMethod::name`]).
    pub method: &'static str,
    /// Output lobes of our solve (0 for the conditional solve, which forms none).
    pub output_lobes: usize,
    /// The WoS sweep, fewest walks first.
    pub wos: Vec<WosPoint>,
    /// Walks per pixel WoS needs for our error (extrapolated).
    pub wos_walks_for_equal_error: f64,
    /// WoS time for our error, seconds (extrapolated).
    pub wos_seconds_for_equal_error: f64,
    /// WoS time for our error over our solve time.
    pub equal_error_time_ratio: f64,
    /// `(caption, path relative to the page)` of the case's images.
    pub images: Vec<(String, String)>,
}

/// `|a − b|` per sample.
fn abs_diff(a: &Image, b: &Image) -> Result<Image> {
    let data = a.data.iter().zip(&b.data).map(|(x, y)| (x - y).abs()).collect();
    Image::from_data(a.width, a.height, a.channels, data)
}

impl DomainRun<'_> {
    /// Every held-out case (with opposite values on the faces of each slit) at each of the demo's
    /// sizes: our error and time, the WoS sweep and its equal-error extrapolation, and the images
    /// (written under the page folder).
    pub fn accuracy(&self) -> Result<Vec<CaseResult>> {
        let mut out = Vec::new();
        for &size in &self.config.sizes {
            out.extend(self.accuracy_at(size)?);
        }
        Ok(out)
    }

    /// [`Self::accuracy`] at size² pixels. Every case's reference, and each WoS run of the sweep,
    /// comes from one set of walks for all cases ([`wos::solve_many_with`]): the walks take the
    /// time, so a case's WoS time is the shared run's.
    fn accuracy_at(&self, size: u32) -> Result<Vec<CaseResult>> {
        let mask = self.error_mask(size)?;
        let Some(&w_max) = self.config.wos_walks.last() else {
            return Err(GiloError::InvalidArgument("the demo needs at least one WoS walk count".into()));
        };
        let mut out = Vec::new();
        // One solver per size, as a user holds one: its interior, unit response and boundary
        // layer are made once, and each case times its solve alone.
        let setup = std::time::Instant::now();
        let solver = self.solver(size, &SolveSettings::exact(Backend::Cpu))?;
        let setup_seconds = setup.elapsed().as_secs_f64();
        let no_layer =
            self.solver(size, &SolveSettings { boundary_layer: false, ..SolveSettings::exact(Backend::Cpu) })?;
        let cases = [held_out_cases()?, slit_face_cases(&self.domain)?].concat();
        let values = self.case_values(&cases)?;
        let functions: Vec<_> = values.iter().map(|v| move |z: f64| v.eval(z)).collect();
        let references = self.references(&functions, size, &mask)?;
        // The baseline walks with the reference's shell, so its error is noise, not bias.
        let options = WosOptions::accurate(&self.domain);
        let sweeps = self
            .config
            .wos_walks
            .iter()
            .map(|&walks| {
                wos::solve_many_with(&self.domain, &functions, size, size, walks, 100 + u64::from(walks), &options)
            })
            .collect::<Result<Vec<_>>>()?;
        for (k, ((case, g), r)) in cases.into_iter().zip(references).enumerate() {
            let (ours, t_ours) = median_seconds(5, || solver.solve(&g))?;
            let err = metrics::rel_l2(&ours.image, &r.image, Some(&mask))?;
            let err_without_layer = metrics::rel_l2(&no_layer.solve(&g)?.image, &r.image, Some(&mask))?;
            let mut sweep = Vec::new();
            for (&walks, run) in self.config.wos_walks.iter().zip(&sweeps) {
                let e = metrics::rel_l2(&run[k].image, &r.image, Some(&mask))?;
                sweep.push(WosPoint { walks, seconds: run[k].stats.seconds, rel_l2: e });
            }
            let last = &sweep[sweep.len() - 1];
            let e_wos = (last.rel_l2.powi(2) - r.noise.powi(2)).max(0.0).sqrt();
            let e_target = (err * err - r.noise * r.noise).max(1e-6).sqrt();
            let walks_equal = f64::from(w_max) * (e_wos / e_target).powi(2);
            let t_equal = last.seconds * walks_equal / f64::from(w_max);
            // A reference on a lattice of pixels has no image to show.
            let images = if self.is_disk() || self.reference_stride(size) == 1 {
                let first = (sweep[0].seconds, &sweeps[0][k].image);
                self.case_images(&format!("case{k}_{size}"), size, &ours.image, t_ours, first, &r.image)?
            } else {
                Vec::new()
            };
            out.push(CaseResult {
                case: case.to_string(),
                size,
                rel_l2: err,
                rel_l2_without_layer: err_without_layer,
                reference_noise: r.noise,
                reference_seconds: r.seconds,
                solve_seconds: t_ours,
                setup_seconds,
                method: solver.method_for(&g)?.name(),
                output_lobes: ours.output.len(),
                wos: sweep,
                wos_walks_for_equal_error: walks_equal,
                wos_seconds_for_equal_error: t_equal,
                equal_error_time_ratio: t_equal / t_ours,
                images,
            });
        }
        Ok(out)
    }

    /// The images of one case: ours (solved in `t_ours` s), WoS at the fewest walks (`wos`: its
    /// seconds and image), the reference and both error maps, as `(caption, path)`.
    fn case_images(
        &self,
        tag: &str,
        size: u32,
        ours: &Image,
        t_ours: f64,
        (t_wos, wos): (f64, &Image),
        reference: &Image,
    ) -> Result<Vec<(String, String)>> {
        let w_first = self.config.wos_walks[0];
        let (e_ours, e_wos) = (abs_diff(ours, reference)?, abs_diff(wos, reference)?);
        // One scale per row: the solutions over the reference's range, both errors over
        // [0, 10% of the reference's peak], so the images can be compared by eye.
        let (lo, hi) = reference.data.iter().fold((0.0f32, 0.0f32), |(a, b), v| (a.min(*v), b.max(*v)));
        let (u_range, e_range) = ([lo, hi], [0.0, 0.1 * reference.max_abs()]);
        Ok(vec![
            (format!("ours ({:.2} ms)", 1e3 * t_ours), self.write_image(ours, &format!("{tag}_ours.png"), u_range)?),
            (
                format!("WoS {w_first} walk/px ({t_wos:.3} s)"),
                self.write_image(wos, &format!("{tag}_wos.png"), u_range)?,
            ),
            (
                format!("reference ({})", self.reference_label(size)),
                self.write_image(reference, &format!("{tag}_reference.png"), u_range)?,
            ),
            (
                format!("|ours − reference| (max {:.3})", e_ours.max_abs()),
                self.write_image(&e_ours, &format!("{tag}_error_ours.png"), e_range)?,
            ),
            (
                format!("|WoS − reference| (max {:.3})", e_wos.max_abs()),
                self.write_image(&e_wos, &format!("{tag}_error_wos.png"), e_range)?,
            ),
        ])
    }

    /// Adds, per size of `cases` (in their order), the accuracy table, the speed-against-error
    /// plot and each case's images to `page`.
    pub fn accuracy_section(&self, cases: &[CaseResult], page: &mut HtmlPage) {
        let mut start = 0;
        while start < cases.len() {
            let size = cases[start].size;
            let end = start + cases[start..].iter().take_while(|c| c.size == size).count();
            self.accuracy_section_at(size, &cases[start..end], page);
            start = end;
        }
    }

    /// [`Self::accuracy_section`] for the cases of one size.
    fn accuracy_section_at(&self, size: u32, cases: &[CaseResult], page: &mut HtmlPage) {
        let metric = if self.is_disk() { "r ≤ 0.95" } else { "interior" };
        let w_first = self.config.wos_walks.first().copied().unwrap_or(1);
        page.subheading(&format!(
            "{}: accuracy on unseen boundary values ({size}², {metric}, kernel of {} lobes)",
            self.name,
            self.kernel.len()
        ));
        let rows: Vec<Vec<String>> = cases
            .iter()
            .map(|c| {
                vec![
                    c.case.clone(),
                    pct(c.rel_l2),
                    pct((c.rel_l2.powi(2) - c.reference_noise.powi(2)).max(0.0).sqrt()),
                    pct(c.rel_l2_without_layer),
                    pct(c.reference_noise),
                    format!("{:.2} ms", 1e3 * c.solve_seconds),
                    format!("{:.3} s / {}", c.wos[0].seconds, pct(c.wos[0].rel_l2)),
                    format!("{:.0}", c.wos_walks_for_equal_error),
                    format!("{:.1} s", c.wos_seconds_for_equal_error),
                    format!("{:.0}×", c.equal_error_time_ratio),
                ]
            })
            .collect();
        let wos_first = format!("WoS {w_first} walk/px");
        page.table(
            &[
                "case",
                "ours rel L2",
                "ours net of the noise √(e² − n²)",
                "ours without the boundary layer",
                "reference noise",
                "ours solve",
                &wos_first,
                "WoS walks for our error",
                "WoS time for our error",
                "time ratio",
            ],
            &rows,
        );
        if let Some(c) = cases.first() {
            let reference = if self.is_disk() {
                "Reference: the closed form.".to_string()
            } else {
                format!(
                    "Reference: {}, one run of {:.0} s for every case.",
                    self.reference_label(size),
                    c.reference_seconds
                )
            };
            page.paragraph(&format!(
                "Ours solve: one solve (median of 5) by a solver made once for this size, as a user would hold one; \
                 making it (the interior, the unit response K[1] and the boundary layer) took {:.2} ms, once for \
                 every case. The time ratio is WoS's time for our error over ours solve. {reference}",
                1e3 * c.setup_seconds,
            ));
        }
        let mut series = Vec::new();
        for (k, c) in cases.iter().enumerate() {
            series.push(Series::line(
                &format!("WoS, {}", c.case),
                c.wos.iter().map(|w| (w.seconds, w.rel_l2)).collect(),
                k,
            ));
            series.push(Series::points(&format!("ours, {}", c.case), vec![(c.solve_seconds, c.rel_l2)], k));
        }
        page.figures(&[speed_against_error(&format!("{}: speed against error, {size}²", self.name), &series)]);
        if cases.iter().all(|c| c.images.is_empty()) {
            page.paragraph(&format!(
                "The reference runs on every {}th pixel at this size (errors are over those pixels), so it has no \
                 image to show.",
                self.reference_stride(size)
            ));
            return;
        }
        page.paragraph(
            "Images per case share one colour scale: the solutions that of the reference (viridis, or blue–white–red \
             for signed values), both error maps 0 to 10% of the reference's peak. Pixels outside the domain are 0.",
        );
        for c in cases {
            let images: Vec<(String, &str)> =
                c.images.iter().map(|(cap, src)| (format!("{}: {cap}", c.case), src.as_str())).collect();
            let refs: Vec<(&str, &str)> = images.iter().map(|(a, b)| (a.as_str(), *b)).collect();
            page.images(&refs);
        }
    }

    /// The disk's narrow spikes at the demo size and at twice it (between the reference's pixels).
    pub(super) fn spikes(&self, page: &mut HtmlPage) -> Result<Value> {
        let sizes = [self.first_size(), 2 * self.first_size()];
        let (mut rows, mut out) = (Vec::new(), Vec::new());
        for (case, g) in spike_cases()? {
            let mut row = vec![case.to_string()];
            let values = SpanValues::new(&g, &self.domain.z_spans())?;
            for size in sizes {
                let exact = disk::closed_form_image(&|z: f64| values.eval(z), size, size)?;
                let ours = self.solve(&g, size, &SolveSettings::exact(Backend::Cpu))?;
                let err = disk::rel_l2_within(&ours.image, &exact, 0.95)?;
                row.push(pct(err));
                out.push(json!({"case": case, "size": size, "rel_l2": err}));
            }
            rows.push(row);
        }
        page.subheading(&format!("{}: narrow spikes (σ = 0.025) against the closed form, r ≤ 0.95", self.name));
        page.table(&["case", &format!("{}²", sizes[0]), &format!("{}²", sizes[1])], &rows);
        Ok(json!(out))
    }
}
