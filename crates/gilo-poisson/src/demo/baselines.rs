//! The fixed-basis baselines at the kernel's float count.

use super::{DomainRun, pct};
use crate::baselines::VertexBaseline;
use crate::baselines::gauss1d::Gaussians1d;
use crate::baselines::haar::HaarTopK;
use crate::boundary::held_out_cases;
use crate::solve::SolveSettings;
use gilo_core::Result;
use gilo_image::metrics;
use gilo_raster::render::Backend;
use gilo_report::HtmlPage;
use serde_json::{Value, json};

impl DomainRun<'_> {
    /// Haar top-K and K 1D Gaussians per vertex at the kernel's float count, against ours.
    pub(super) fn baselines(&self, page: &mut HtmlPage) -> Result<Value> {
        let (res, nv) = (64u32, 17usize);
        let volume = crate::reference::harmonic_measure(&self.domain, res, res, 64, 2000, 3)?;
        let floats = self.kernel.len() * 10;
        let k_haar = (floats / (2 * nv * nv)).max(1);
        let k_gauss = (floats / (3 * nv * nv)).max(1);
        let haar = HaarTopK::build(&volume, nv, nv, k_haar)?;
        let gauss = Gaussians1d::build(&volume, nv, nv, k_gauss)?;
        let mask = self.error_mask(res)?;
        let mut errors: Vec<(String, usize, Vec<f64>)> = vec![
            (format!("ours ({} 3D lobes)", self.kernel.len()), floats, vec![]),
            (format!("Haar top-{k_haar} per vertex ({nv}×{nv})"), haar.floats(), vec![]),
            (format!("{k_gauss} 1D Gaussians per vertex ({nv}×{nv})"), gauss.floats(), vec![]),
        ];
        let cases = held_out_cases()?;
        let values = self.case_values(&cases)?;
        let functions: Vec<_> = values.iter().map(|v| move |z: f64| v.eval(z)).collect();
        let references = self.references(&functions, res, &mask)?;
        for (((_, g), f), r) in cases.iter().zip(&functions).zip(&references) {
            let ours = self.solve(g, res, &SolveSettings::exact(Backend::Cpu))?;
            errors[0].2.push(metrics::rel_l2(&ours.image, &r.image, Some(&mask))?);
            errors[1].2.push(metrics::rel_l2(&haar.solve(f), &r.image, Some(&mask))?);
            errors[2].2.push(metrics::rel_l2(&gauss.solve(f), &r.image, Some(&mask))?);
        }
        let mut header = vec!["method", "floats"];
        header.extend(cases.iter().map(|(n, _)| *n));
        let rows: Vec<Vec<String>> = errors
            .iter()
            .map(|(n, f, e)| [n.clone(), f.to_string()].into_iter().chain(e.iter().map(|x| pct(*x))).collect())
            .collect();
        page.subheading(&format!("{}: equal-float baselines (relative L2 at {res}²)", self.name));
        page.paragraph(&format!(
            "Baselines compress a WoS harmonic measure ({res}², 64 bins, 2000 walks) per vertex and interpolate bilinearly."
        ));
        page.table(&header, &rows);
        Ok(json!(errors.iter().map(|(n, f, e)| json!({"method": n, "floats": f, "rel_l2": e})).collect::<Vec<_>>()))
    }
}
