//! The exact-solution step: harmonic functions of the plane, whose boundary values make them the
//! solution on any domain, solved by the kernel and compared pixel by pixel with no Monte Carlo
//! noise ([`crate::harmonic`]).

use super::{DomainRun, pct};
use crate::harmonic::{self, CHECK_INSET as INSET, CHECK_SAMPLES as SAMPLES, Harmonic};
use crate::solve::SolveSettings;
use gilo_core::Result;
use gilo_raster::render::Backend;
use gilo_report::HtmlPage;
use serde_json::{Value, json};

impl DomainRun<'_> {
    /// Every non-constant [`Harmonic`] at each of the demo's sizes: rel L2 and worst pixel over
    /// the interior and beyond [`CHECK_INSET`](crate::harmonic::CHECK_INSET), the rim's mean
    /// signed error, and the error maps.
    pub(super) fn harmonic(&self, page: &mut HtmlPage) -> Result<Value> {
        let mut out = Vec::new();
        for &size in &self.config.sizes {
            out.extend(self.harmonic_at(size, page)?);
        }
        Ok(json!(out))
    }

    /// [`Self::harmonic`] at size² pixels: its rows, and its section on `page`.
    fn harmonic_at(&self, size: u32, page: &mut HtmlPage) -> Result<Vec<Value>> {
        let (mut rows, mut out, mut images) = (Vec::new(), Vec::new(), Vec::new());
        let solver = self.solver(size, &SolveSettings::exact(Backend::Cpu))?;
        let no_layer =
            self.solver(size, &SolveSettings { boundary_layer: false, ..SolveSettings::exact(Backend::Cpu) })?;
        for (k, f) in Harmonic::on(&self.domain).into_iter().enumerate().filter(|(_, f)| *f != Harmonic::One) {
            let start = std::time::Instant::now();
            let c = harmonic::check(&solver, f, SAMPLES, INSET)?;
            let seconds = start.elapsed().as_secs_f64();
            let without_layer = harmonic::check(&no_layer, f, SAMPLES, INSET)?.all.rel_l2;
            let peak = f.exact_image(&self.domain, size, size)?.max_abs();
            let src = self.write_image(&c.error, &format!("harmonic_error_{k}_{size}.png"), [0.0, 0.1 * peak])?;
            images.push((format!("{}: |u − f|, 0 to 10% of max |f|", f.name()), src));
            rows.push(vec![
                f.name().to_string(),
                pct(c.all.rel_l2),
                pct(c.all.worst),
                pct(without_layer),
                pct(c.inset.rel_l2),
                pct(c.inset.worst),
                format!("{:+.2e}", c.rim_bias),
            ]);
            out.push(json!({"function": f.name(), "size": size, "rel_l2": c.all.rel_l2, "worst_pixel": c.all.worst,
                "rel_l2_without_layer": without_layer,
                "inset": INSET, "inset_rel_l2": c.inset.rel_l2, "inset_worst_pixel": c.inset.worst,
                "rim_bias": c.rim_bias, "seconds": seconds}));
        }
        page.subheading(&format!("{}: exact harmonic solutions ({size}², {} lobes)", self.name, self.kernel.len()));
        page.paragraph(&format!(
            "A harmonic function of the plane is the solution on any domain for its own boundary values, so these \
             errors carry no reference noise. Boundary values: {SAMPLES} samples fitted as a CSV is. The worst pixel \
             is max |u − f| / max |f|; the inset columns leave out the pixels within {INSET} of the boundary, where \
             the kernel must approach a delta."
        ));
        page.table(
            &[
                "f",
                "rel L2",
                "worst pixel",
                "rel L2 without the boundary layer",
                "rel L2 (inset)",
                "worst (inset)",
                "rim bias",
            ],
            &rows,
        );
        let refs: Vec<(&str, &str)> = images.iter().map(|(a, b)| (a.as_str(), b.as_str())).collect();
        page.images(&refs);
        Ok(out)
    }
}
