//! The 4D transport kernel (`gilo prt fit` and `gilo prt relight --operator K` as a library):
//! the built-in plane-occluders scene at a coarse ground, its transport, one kernel per
//! lightmap chart fitted at F floats per vertex, then relit in closed form under a small sky
//! and compared with the exact transport and with SH at about the same floats. Prints a
//! markdown table and writes the merged-splat lightmap to `prt_kernel_lightmap.exr`.
//!
//! Run with `cargo run --release --example prt_kernel`.

use gilo_core::cull::CullPolicy;
use gilo_core::io::Shard;
use gilo_core::{Mixture, Result};
use gilo_prt::charts::ChartAtlas;
use gilo_prt::envfit::octahedral_folding;
use gilo_prt::kernel::TransportKernel;
use gilo_prt::kernel_fit::{KernelFitOptions, KernelSize, fit_kernel};
use gilo_prt::operator::{FitOptions, Method, prepare_env_mixture, project, relight};
use gilo_prt::scene::PrtScene;
use gilo_prt::transport::{Transport, TransportOptions, compute_transport};
use gilo_raster::render::Backend;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

/// A sky of three lobes, one at the ground's zenith (the top edge's midpoint), with the fold
/// images `gilo prt env` would write.
fn sky() -> Result<Mixture> {
    let mut m = Mixture::new(2, 3)?;
    for (mean, w, s) in
        [([0.5, 0.95], [2.0, 1.8, 1.5], 0.1), ([0.3, 0.75], [0.4, 0.5, 0.9], 0.12), ([0.7, 0.6], [1.0, 0.7, 0.4], 0.05)]
    {
        let cov = [s * s, 0.0, 0.0, s * s];
        m.push(&w, &mean, &cov)?;
        for map in octahedral_folding().maps {
            m.push(&w, &[map.sign * mean[0] + map.offset[0], map.sign * mean[1] + map.offset[1]], &cov)?;
        }
    }
    Ok(m)
}

/// Relative MSE over vertices and channels.
fn rel_mse(x: &[[f64; 3]], reference: &[[f64; 3]]) -> f64 {
    gilo_prt::operator::vertex_errors(x, reference).1
}

fn main() -> Result<()> {
    let scene = PrtScene::plane_occluders(24, None)?;
    let options = TransportOptions { res: 8, bounces: 0, spp: 4, bounce_rays: 1, seed: 1 };
    let run = compute_transport(&scene, &options, Shard::WHOLE, "plane-occluders", None, None, &|_| {})?;
    let transport = Transport::from_set(&run.set)?;
    let provenance = run.set.provenance.clone();
    let env = sky()?;
    let project_as = |method: Method| {
        project(transport.clone(), provenance.clone(), method, FitOptions { iterations: 0, seed: 1 }, &|_| {})
    };
    let exact_op = project_as(Method::Exact)?;
    let exact = relight(&exact_op, &prepare_env_mixture(&exact_op, &env)?)?;
    let atlas = ChartAtlas::new(&scene, 128)?;
    println!("| method | floats per vertex | rel MSE against exact | seconds (fit) |");
    println!("|---|---|---|---|");
    for f in [9.0, 16.0] {
        let start = Instant::now();
        let fit_options = KernelFitOptions { size: KernelSize::FloatsPerVertex(f), iterations: 800, seed: 1 };
        let (_, fitted) =
            fit_kernel(&transport, &atlas, &fit_options, Backend::Cpu, None, &AtomicBool::new(false), &|_| {})?;
        let seconds = start.elapsed().as_secs_f64();
        let (kernels, _) = fitted.expect("not interrupted");
        let kernel =
            TransportKernel::new(kernels, &atlas, transport.res, &provenance.scene_hash, serde_json::json!({}))?;
        let lit = kernel.apply(&env, &CullPolicy { mass_eps: Some(1e-7), sigma_k: None })?;
        let relit = kernel.vertex_radiance(&lit)?;
        println!("| kernel | {:.1} | {:.4} | {seconds:.1} |", kernel.floats_per_vertex(), rel_mse(&relit, &exact));
        if f == 16.0 {
            let lightmap = kernel.splat_lightmap(&atlas, &lit, Backend::Cpu, Some(1e-4))?;
            lightmap.write(std::path::Path::new("prt_kernel_lightmap.exr"))?;
        }
    }
    for order in [3, 4] {
        let method = Method::Sh(order);
        let op = project_as(method)?;
        let relit = relight(&op, &prepare_env_mixture(&op, &env)?)?;
        println!("| {method} | {} | {:.4} | – |", method.floats_per_vertex(transport.res, 1), rel_mse(&relit, &exact));
    }
    Ok(())
}
