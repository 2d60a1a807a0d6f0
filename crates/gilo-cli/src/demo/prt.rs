//! The PRT section: the built-in plane-occluders scene at a 12×12 ground, its transport at
//! R = 8, one 4D kernel per lightmap chart fitted at F = 9 and 16 floats per vertex, relit in
//! closed form under a sky fitted from a synthetic sunrise, against the exact transport and
//! beside SH, Haar and per-vertex 2D Gaussians at about the same floats; then the exact
//! lightmap, the kernel's merged masked splat and their difference. `gilo prt fit` and the
//! `prt_kernel` example are the full-size versions.

use super::DemoArgs;
use gilo_core::cull::CullPolicy;
use gilo_core::io::Shard;
use gilo_core::{GiloError, Mixture};
use gilo_image::Image;
use gilo_prt::charts::ChartAtlas;
use gilo_prt::envfit::{EnvFitOptions, fit_env};
use gilo_prt::kernel::TransportKernel;
use gilo_prt::kernel_fit::{KernelFitOptions, KernelSize, fit_kernel};
use gilo_prt::lightmap::bake_lightmap;
use gilo_prt::operator::{FitOptions, Method, prepare_env_mixture, project, relight};
use gilo_prt::scene::PrtScene;
use gilo_prt::synthetic_env::sunrise;
use gilo_prt::transport::{Transport, TransportOptions, compute_transport};
use gilo_raster::render::Backend;
use gilo_report::HtmlPage;
use serde_json::{Value, json};
use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

/// Ground quads per side, octahedral R, atlas N, fitter iterations per chart.
const GROUND: u32 = 12;
const OCT_RES: usize = 8;
const ATLAS: u32 = 64;
const ITERATIONS: usize = 1200;

/// Relative MSE over vertices and channels.
fn rel_mse(x: &[[f64; 3]], reference: &[[f64; 3]]) -> f64 {
    gilo_prt::operator::vertex_errors(x, reference).1
}

/// The grey level (mean of RGB) of an RGB image.
fn grey(image: &Image) -> Result<Image, GiloError> {
    let data = image.data.chunks_exact(3).map(|p| (p[0] + p[1] + p[2]) / 3.0).collect();
    Image::from_data(image.width, image.height, 1, data)
}

/// Fits the kernels, relights every method and adds the section.
pub(super) fn section(_: &DemoArgs, out: &Path, page: &mut HtmlPage) -> Result<Value, GiloError> {
    let start = Instant::now();
    let scene = PrtScene::plane_occluders(GROUND, None)?;
    let options = TransportOptions { res: OCT_RES, bounces: 0, spp: 4, bounce_rays: 1, seed: 1 };
    let run = compute_transport(&scene, &options, Shard::WHOLE, "plane-occluders", None, None, &|_| {})?;
    let transport = Transport::from_set(&run.set)?;
    let provenance = run.set.provenance.clone();
    let env_options = EnvFitOptions { res: 32, iterations: 300, linear_iterations: 100, ..EnvFitOptions::new(20) };
    let env: Mixture = fit_env(&sunrise()?, 0.0, &env_options, &mut |_| {})?.mixture;
    let project_as = |method: Method| {
        project(transport.clone(), provenance.clone(), method, FitOptions { iterations: 200, seed: 1 }, &|_| {})
    };
    let exact_op = project_as(Method::Exact)?;
    let exact = relight(&exact_op, &prepare_env_mixture(&exact_op, &env)?)?;
    let mut rows = Vec::new();
    let mut table = Vec::new();
    for method in
        [Method::Sh(3), Method::Sh(4), Method::Haar(4), Method::Haar(8), Method::Gauss2d(2), Method::Gauss2d(3)]
    {
        let op = project_as(method)?;
        let e = rel_mse(&relight(&op, &prepare_env_mixture(&op, &env)?)?, &exact);
        let floats = method.floats_per_vertex(OCT_RES, 1) as f64;
        table.push(vec![method.to_string(), format!("{floats:.1}"), format!("{e:.2e}"), "–".into()]);
        rows.push(json!({"method": method.to_string(), "floats_per_vertex": floats, "rel_mse": e}));
    }
    let atlas = ChartAtlas::new(&scene, ATLAS)?;
    let mut lightmaps = None;
    for f in [9.0, 16.0] {
        let fit_start = Instant::now();
        let fit_options = KernelFitOptions { size: KernelSize::FloatsPerVertex(f), iterations: ITERATIONS, seed: 1 };
        let (_, fitted) =
            fit_kernel(&transport, &atlas, &fit_options, Backend::Cpu, None, &AtomicBool::new(false), &|_| {})?;
        let fit_seconds = fit_start.elapsed().as_secs_f64();
        let (kernels, _) = fitted.ok_or_else(|| GiloError::InvalidArgument("the kernel fit was interrupted".into()))?;
        let kernel = TransportKernel::new(kernels, &atlas, OCT_RES, &provenance.scene_hash, json!({}))?;
        let lit = kernel.apply(&env, &CullPolicy::default())?;
        let relit = kernel.vertex_radiance(&lit)?;
        let e = rel_mse(&relit, &exact);
        let floats = kernel.floats_per_vertex();
        table.push(vec![
            format!("4D kernel, F = {f}"),
            format!("{floats:.1}"),
            format!("{e:.2e}"),
            format!("{fit_seconds:.1}"),
        ]);
        rows.push(json!({"method": "kernel", "floats_per_vertex": floats, "rel_mse": e, "fit_seconds": fit_seconds,
                         "lobes": kernel.kernels.mixture.len(), "output_lobes": lit.lobes.len()}));
        if f == 16.0 {
            lightmaps = Some((
                bake_lightmap(&scene, &exact, ATLAS)?.0,
                kernel.splat_lightmap(&atlas, &lit, Backend::Cpu, None)?,
            ));
        }
    }
    let dir = out.join("prt");
    std::fs::create_dir_all(&dir).map_err(|e| GiloError::Io(e).in_file(&dir))?;
    let mut images = Vec::new();
    if let Some((exact_map, kernel_map)) = lightmaps {
        let (exact_grey, kernel_grey) = (grey(&exact_map)?, grey(&kernel_map)?);
        let peak = exact_grey.data.iter().fold(0.0f32, |a, &v| a.max(v));
        // The splat covers chart texels only; the bake also dilates two texels past them.
        let difference: Vec<f32> = exact_grey
            .data
            .iter()
            .zip(&kernel_grey.data)
            .zip(&atlas.texel_charts)
            .map(|((a, b), chart)| if chart.is_some() { (a - b).abs() } else { 0.0 })
            .collect();
        let difference = Image::from_data(ATLAS, ATLAS, 1, difference)?;
        for (name, image, hi) in
            [("exact", &exact_grey, peak), ("kernel", &kernel_grey, peak), ("difference", &difference, 0.1 * peak)]
        {
            let src = format!("prt/lightmap_{name}.png");
            image.write_png_range(&out.join(&src), 0.0, hi)?;
            images.push((name, src));
        }
    }
    page.heading("PRT: 4D transport kernels per lightmap chart (paper §5.2)");
    page.paragraph(&format!(
        "The built-in plane-occluders scene ({} vertices) at R = {OCT_RES}, lit by a synthetic sunrise fitted as 20 \
         lobes over the octahedral square. Each lightmap chart gets one kernel K(u, v, s, t), fitted from direction \
         slices (its lightmap per octahedral texel) and vertex slices (each vertex's transport), {ITERATIONS} \
         iterations per chart; relighting applies it to the sky in closed form. The error is the relative MSE \
         against the exact transport (the floor of every method) over all vertices. The box faces, 4 vertices a \
         chart, share little; the ground's chart shares its lobes over {} vertices.",
        transport.vertices,
        (GROUND + 1) * (GROUND + 1)
    ));
    page.table(&["method", "floats per vertex", "rel MSE against exact", "fit s"], &table);
    page.paragraph(&format!(
        "The {ATLAS}² lightmap at F = 16: exact (baked from the vertex values, dilated 2 texels past each chart), \
         the kernel's merged masked splat, and |difference| at 10× the scale (grey levels). The difference shows \
         where this kernel falls short of SH: the boxes' shadows on the ground, a thin sheet in (u, v, s, t) that \
         few Gaussians cover, and the small box faces."
    ));
    page.images(&images.iter().map(|(a, b)| (*a, b.as_str())).collect::<Vec<_>>());
    Ok(json!({"vertices": transport.vertices, "oct_res": OCT_RES, "atlas": ATLAS, "methods": rows,
              "seconds": start.elapsed().as_secs_f64()}))
}
