//! The spectral section: the embedded fluorescent material (HERPIORA) fitted as a hybrid
//! operator `K_off + r·δ`, its colour after 1 and 3 bounces under three illuminants against the
//! dense product of the measured matrix (ΔE00, beside the equal-float piecewise-constant
//! matrix), and a swatch image of the one-bounce colours; then the shipped direct-light scene
//! rendered small with HWSS and with the closed-form FWD at equal spp (`gilo spectral demo` is
//! the full equal-time comparison).

use super::DemoArgs;
use gilo_core::GiloError;
use gilo_image::Image;
use gilo_report::HtmlPage;
use gilo_spectral::bias::{Illuminant, bias_rows};
use gilo_spectral::bispectral::parse_bfc;
use gilo_spectral::colour::cmf_table;
use gilo_spectral::dense::{DenseOperator, Grid};
use gilo_spectral::material_fit::{MaterialFitOptions, fit_material};
use gilo_spectral::measured::MeasuredOperator;
use gilo_spectral::reflected::{DenseSetup, Method, closed_form_colour};
use gilo_spectral::render::compare::Reference;
use gilo_spectral::render::estimator::Estimator;
use gilo_spectral::render::film::{RenderSettings, render};
use gilo_spectral::spectrum_fit::{DEFAULT_CMF_LOBES, fit_cmf};
use serde_json::{Value, json};
use std::path::Path;
use std::time::Instant;

/// Daylight, incandescent and a narrow-line fluorescent lamp.
const ILLUMINANTS: [&str; 3] = ["D65", "A", "FL11"];
/// Bounce counts of the table.
const BOUNCES: [usize; 2] = [1, 3];
/// Swatch side and the gap between swatches, pixels.
const SWATCH: usize = 64;
const GAP: usize = 6;

/// One row per illuminant: the measured colour on the left, ours on the right (linear sRGB),
/// on a black ground.
fn swatches(colours: &[([f64; 3], [f64; 3])]) -> Result<Image, GiloError> {
    let (w, h) = (2 * SWATCH + 3 * GAP, colours.len() * (SWATCH + GAP) + GAP);
    let mut data = vec![0.0f32; w * h * 3];
    for (row, pair) in colours.iter().enumerate() {
        for (col, rgb) in [pair.0, pair.1].iter().enumerate() {
            let (x0, y0) = (GAP + col * (SWATCH + GAP), GAP + row * (SWATCH + GAP));
            for y in y0..y0 + SWATCH {
                for x in x0..x0 + SWATCH {
                    for c in 0..3 {
                        data[(y * w + x) * 3 + c] = rgb[c].max(0.0) as f32;
                    }
                }
            }
        }
    }
    Image::from_data(w as u32, h as u32, 3, data)
}

/// Side of the demo render, pixels; its spp; the reference's spp.
const RENDER_SIDE: u32 = 32;
const RENDER_SPP: u32 = 16;
const RENDER_REFERENCE_SPP: u32 = 256;

/// The shipped direct-light scene with HWSS and FWD at [`RENDER_SPP`] against the dense
/// reference: previews and the mean ΔE00 of each.
fn render_part(out: &Path, page: &mut HtmlPage) -> Result<Value, GiloError> {
    let scenes = gilo_spectral::render::shipped::write_scenes(&out.join("spectral/scenes"))?;
    let mut scene = gilo_spectral::render::scene::Scene::read(&scenes.direct)?;
    scene.size = (RENDER_SIDE, RENDER_SIDE);
    let settings = |estimator, seed| RenderSettings { estimator, max_depth: scene.max_depth, seed };
    let reference_film = render(&scene, &settings(Estimator::Reference, 2), 0..RENDER_REFERENCE_SPP, &|| {})?;
    let reference = Reference::new(&reference_film);
    let mut rows = Vec::new();
    let mut images = vec![("reference".to_string(), "spectral/render_reference.png".to_string())];
    reference_film.srgb_image()?.write(&out.join(&images[0].1))?;
    for e in [Estimator::Hwss, Estimator::Fwd] {
        let start = Instant::now();
        let film = render(&scene, &settings(e, 1), 0..RENDER_SPP, &|| {})?;
        let seconds = start.elapsed().as_secs_f64();
        let err = reference.error(&film.mean());
        let src = format!("spectral/render_{e}.png");
        film.srgb_image()?.write(&out.join(&src))?;
        images.push((format!("{e}, {RENDER_SPP} spp: mean ΔE00 {:.2}", err.mean_delta_e), src));
        rows.push(json!({"estimator": e.name(), "seconds": seconds, "error": err}));
    }
    page.paragraph(&format!(
        "The shipped direct-light scene (a fluorescent bunny under a 450 nm source, after the paper's Fig. 25) at \
         {RENDER_SIDE}×{RENDER_SIDE}: hero-wavelength sampling against the closed-form FWD at {RENDER_SPP} spp, and \
         the dense 5 nm reference at {RENDER_REFERENCE_SPP} spp. `gilo spectral demo` compares every estimator at \
         equal time."
    ));
    page.images(&images.iter().map(|(a, b)| (a.as_str(), b.as_str())).collect::<Vec<_>>());
    Ok(json!({"size": RENDER_SIDE, "spp": RENDER_SPP, "reference_spp": RENDER_REFERENCE_SPP, "estimators": rows}))
}

/// Fits the material, measures the colours and adds the section.
pub(super) fn section(_: &DemoArgs, out: &Path, page: &mut HtmlPage) -> Result<Value, GiloError> {
    let material = parse_bfc("HERPIORA".into(), gilo_spectral::HERPIORA_BFC)?;
    let measured = MeasuredOperator::new(&material);
    let start = Instant::now();
    let fit = fit_material(&measured, &MaterialFitOptions::default())?;
    let fit_seconds = start.elapsed().as_secs_f64();
    let cmf_t = cmf_table();
    let (cmf, _) = fit_cmf(&cmf_t, DEFAULT_CMF_LOBES)?;
    let illuminants: Vec<Illuminant> = ILLUMINANTS.iter().map(|n| Illuminant::embedded(n)).collect::<Result<_, _>>()?;
    let rows = bias_rows(&measured, &fit.operator, &cmf_t, &cmf, &illuminants, &BOUNCES)?;
    let grid = Grid::default();
    let reference = DenseOperator::from_parts(grid.clone(), |l| measured.reflectance(l), |o, i| measured.density(o, i));
    let cmf_dense = [0, 1, 2].map(|c| grid.sample_table(&cmf_t, c));
    let mut colours = Vec::new();
    for ill in &illuminants {
        let setup =
            DenseSetup { grid: grid.clone(), cmf: cmf_dense.clone(), illuminant: grid.sample_table(&ill.table, 0) };
        let truth = setup.colour(&reference, 1)?;
        let ours = closed_form_colour(&fit.operator, &ill.mixture, &cmf, 1, Method::Bwd)?;
        colours.push((truth.linear_srgb, ours.linear_srgb));
    }
    let swatch = "spectral/swatches.png";
    std::fs::create_dir_all(out.join("spectral")).map_err(|e| GiloError::Io(e).in_file(out.join("spectral")))?;
    swatches(&colours)?.write(&out.join(swatch))?;

    page.heading("Spectral: a fluorescent material (paper §6.1)");
    page.paragraph(
        "The measured HERPIORA re-radiation matrix (BFC-450) fitted as a hybrid operator: Gaussian lobes for the \
         fluorescent part plus a fitted reflectance on the diagonal. Its colour after k bounces is one closed-form \
         chain of applies; the reference is the dense product of the measured matrix at 1 nm. ΔE00 below 1 is \
         about the threshold of a visible difference.",
    );
    page.key_values(&[
        ("operator floats".into(), fit.operator.float_count().to_string()),
        (
            "lobes: off-diagonal / diagonal".into(),
            format!("{} / {}", fit.operator.off().len(), fit.operator.diag().len()),
        ),
        ("off-diagonal rel L2 of the fit".into(), format!("{:.3}", fit.off_rel_l2)),
        ("fit time".into(), format!("{fit_seconds:.1} s")),
    ]);
    let table: Vec<Vec<String>> = rows
        .iter()
        .map(|r| {
            vec![
                r.illuminant.clone(),
                r.bounces.to_string(),
                format!("{:.3}", r.closed_form),
                format!("{:.3}", r.fitted),
                format!("{:.3} ({} floats)", r.piecewise_constant, r.baseline_floats),
            ]
        })
        .collect();
    page.table(
        &[
            "illuminant",
            "bounces k",
            "ΔE00 ours, closed form",
            "ΔE00 ours, sampled densely",
            "ΔE00 piecewise-constant, equal floats",
        ],
        &table,
    );
    let caption = format!(
        "one bounce under {} (top to bottom): measured (left), ours in closed form (right); linear sRGB, one \
         exposure for all, no white balance",
        ILLUMINANTS.join(", ")
    );
    page.images(&[(caption.as_str(), swatch)]);
    let render = render_part(out, page)?;
    Ok(json!({
        "render": render,
        "material": material.name,
        "floats": fit.operator.float_count(),
        "off_rel_l2": fit.off_rel_l2,
        "fit_seconds": fit_seconds,
        "rows": rows,
        "swatch_linear_srgb": colours.iter().zip(ILLUMINANTS).map(|((m, o), n)| json!({"illuminant": n, "measured": m, "ours": o})).collect::<Vec<_>>(),
        "images": [swatch],
    }))
}
