//! `gilo demo`, the showcase, on a small configuration: it prints the page's path, the page
//! references only images that exist and decode, every inline plot is a closed, balanced SVG,
//! and the figures of each section are there.

use std::path::Path;

mod common;
use common::{dir, gilo, json};

/// The values of every `src='…'` attribute in `html`.
fn sources(html: &str) -> Vec<String> {
    html.split("src='").skip(1).filter_map(|s| s.split_once('\'')).map(|(src, _)| src.to_string()).collect()
}

/// The inline `<svg …>…</svg>` figures of `html`.
fn svgs(html: &str) -> Vec<&str> {
    html.match_indices("<svg").map(|(i, _)| &html[i..i + html[i..].find("</svg>").map_or(0, |e| e + 6)]).collect()
}

/// Whether every element of `markup` is closed in order (`<a>…</a>` or `<a/>`; HTML's `img`
/// and `meta` need no closing tag).
fn balanced(markup: &str) -> bool {
    let mut open: Vec<&str> = Vec::new();
    for tag in markup.split('<').skip(1) {
        let Some((inside, _)) = tag.split_once('>') else { return false };
        let name = inside.trim_start_matches('/').split([' ', '/']).next().unwrap_or("");
        if inside.starts_with('/') {
            if open.pop() != Some(name) {
                return false;
            }
        } else if !inside.ends_with('/') && !["img", "meta", "!doctype"].contains(&name) {
            open.push(name);
        }
    }
    open.is_empty()
}

#[test]
fn demo_page_references_images_and_plots_that_parse() {
    let d = dir("showcase");
    let out = gilo(&["demo", "--out", &d.display().to_string(), "--size", "24", "--reference-walks", "32"]);
    let printed = json(&out);
    let page = Path::new(printed["report"].as_str().unwrap());
    assert_eq!(page, d.join("report.html"));
    let html = std::fs::read_to_string(page).unwrap();
    assert!(!html.contains("NaN") && !html.contains("inf"), "non-finite figures on the page");

    let images = sources(&html);
    // Five images per case, three cases per domain, two domains; three harmonic error maps per
    // domain, five domains, and the slit angle's on the open curve; three PRT lightmaps; the
    // spectral swatches, and the spectral render (reference, HWSS, FWD).
    assert_eq!(images.len(), 5 * 3 * 2 + 3 * 5 + 1 + 3 + 1 + 3, "{images:?}");
    for src in &images {
        let image = gilo_image::Image::read(&d.join(src)).unwrap_or_else(|e| panic!("{src}: {e}"));
        assert!(image.width > 0 && image.height > 0 && image.data.iter().all(|v| v.is_finite()), "{src}");
    }
    for name in ["ours", "reference", "error_ours"] {
        assert!(images.iter().any(|s| s == &format!("star/case0_24_{name}.png")), "star {name}");
    }

    let plots = svgs(&html);
    assert_eq!(plots.len(), 2, "one speed-against-error plot per domain");
    for svg in plots {
        assert!(svg.starts_with("<svg") && svg.ends_with("</svg>") && balanced(svg), "{svg}");
        assert!(svg.contains("<polyline") && svg.contains("<circle"), "WoS curves and our points");
    }
    assert!(balanced(&html), "the page's elements nest");

    let report: serde_json::Value = serde_json::from_slice(&std::fs::read(d.join("report.json")).unwrap()).unwrap();
    for domain in ["disk", "star"] {
        let cases = report["poisson"][domain].as_array().unwrap();
        assert_eq!(cases.len(), 3);
        for case in cases {
            assert!(case["rel_l2"].as_f64().unwrap() < 0.5, "{domain}: {case}");
            assert!(case["equal_error_time_ratio"].as_f64().unwrap().is_finite(), "{domain}: {case}");
        }
    }
    for domain in ["disk", "star", "occluder", "open-curve", "octopus"] {
        let rows = report["poisson"]["harmonic"][domain].as_array().unwrap();
        assert_eq!(rows.len(), if domain == "open-curve" { 4 } else { 3 }, "{domain}");
        for row in rows {
            // The slit angle winds through every value at the slit's tips, so its worst pixel
            // may reach the whole range there.
            let worst_bound = if row["function"] == "slit angle/2π" { 1.5 } else { 1.0 };
            assert!(
                row["rel_l2"].as_f64().unwrap() < 0.3 && row["worst_pixel"].as_f64().unwrap() < worst_bound,
                "{domain}: {row}"
            );
        }
    }
    let prt = report["prt"]["methods"].as_array().unwrap();
    assert_eq!(prt.len(), 6 + 2, "six baselines and two kernels");
    for m in prt {
        let e = m["rel_mse"].as_f64().unwrap();
        assert!(e.is_finite() && e > 0.0 && e < 1.0, "{m}");
    }
    let kernels: Vec<_> = prt.iter().filter(|m| m["method"] == "kernel").collect();
    for (k, f) in kernels.iter().zip([9.0, 16.0]) {
        assert!((k["floats_per_vertex"].as_f64().unwrap() - f).abs() < 0.5, "{k}");
    }
    assert_eq!(report["spectral"]["rows"].as_array().unwrap().len(), 3 * 2);
    let render = report["spectral"]["render"]["estimators"].as_array().unwrap();
    let de = |i: usize| render[i]["error"]["mean_delta_e"].as_f64().unwrap();
    assert!(de(1) < de(0), "FWD has less colour error than HWSS at equal spp: {render:?}");
    assert!(report["algebra"]["composed_vs_sequential_max_abs_diff"].as_f64().unwrap() < 1e-10);
    assert!(d.join("k12.safetensors").exists());
}
