//! Precomputed radiance transfer on the built-in `plane-occluders` scene: the transport over
//! 16×16 octahedral texels, the Monte Carlo reference under a synthetic sky with a sun, and
//! the SH and Haar baselines at 16 floats per vertex against it.
//!
//! Run with `cargo run --release --example prt`.

use gilo_core::Result;
use gilo_core::io::Shard;
use gilo_image::Image;
use gilo_prt::envsample::EnvSampler;
use gilo_prt::operator::{FitOptions, prepare_env, project, relight};
use gilo_prt::reference::reference_radiance;
use gilo_prt::transport::compute_transport;
use gilo_prt::{Method, PrtScene, Transport, TransportOptions};
use gilo_scene::directions::equirect_direction;

fn main() -> Result<()> {
    let scene = PrtScene::plane_occluders(24, None)?;
    let opts = TransportOptions { res: 16, bounces: 1, spp: 1, bounce_rays: 32, seed: 1 };
    let run = compute_transport(&scene, &opts, Shard::WHOLE, "plane-occluders", Some(24), None, &|_| {})?;
    println!("transport: {} vertices, {} rays", scene.vertices(), run.rays);
    let provenance = run.set.provenance.clone();
    let transport = Transport::from_set(&run.set)?;

    // A blue sky with a sun 40° above the horizon (a 128×64 equirect map).
    let sun = [0.6f64, 0.64, 0.48];
    let (w, h) = (128, 64);
    let data = (0..h)
        .flat_map(|j| (0..w).map(move |i| equirect_direction(i, j, w, h, 0.0)))
        .flat_map(|d| {
            let toward_sun = d[0] * sun[0] + d[1] * sun[1] + d[2] * sun[2];
            if toward_sun > 0.995 { [400.0f32, 380.0, 350.0] } else { [0.3, 0.45, 0.8] }
        })
        .collect();
    let env = Image::from_data(w, h, 3, data)?;

    // The bounce matches the reference's single pass.
    let truth = reference_radiance(&scene, &EnvSampler::new(&env, 0.0)?, 128, 1, 2, &|_| {})?;
    println!("reference: noise relative MSE {:.2e}", truth.noise_rel_mse());
    let fit = FitOptions { iterations: 0, seed: 0 };
    for method in [Method::Exact, Method::Sh(4), Method::Haar(8)] {
        let op = project(transport.clone(), provenance.clone(), method, fit, &|_| {})?;
        let b = relight(&op, &prepare_env(&op, &env, 0.0)?)?;
        let (mut err, mut norm) = (0.0, 0.0);
        for (x, r) in b.iter().zip(&truth.radiance) {
            for c in 0..3 {
                err += (x[c] - r[c]).powi(2);
                norm += r[c] * r[c];
            }
        }
        let name = method.to_string();
        println!(
            "{name:>7}: {:>4} floats per vertex, relative MSE {:.3e}",
            method.floats_per_vertex(16, op.channels),
            err / norm
        );
    }
    Ok(())
}
