//! Library use of the spectral path tracer: the shipped direct-light scene (a fluorescent bunny
//! under a 450 nm source, after the paper's Fig. 25) rendered small with hero-wavelength
//! sampling and with the closed-form FWD estimator at the same spp, both against the dense
//! reference: FWD has no colour noise.
//!
//! `cargo run --release -p gilo-spectral --example spectral_render`

use gilo_core::Result;
use gilo_spectral::render::compare::Reference;
use gilo_spectral::render::estimator::Estimator;
use gilo_spectral::render::film::{RenderSettings, render};
use gilo_spectral::render::scene::Scene;
use gilo_spectral::render::shipped::write_scenes;

fn main() -> Result<()> {
    let dir = std::env::temp_dir().join(format!("gilo-spectral-example-{}", std::process::id()));
    let scenes = write_scenes(&dir)?;
    let mut scene = Scene::read(&scenes.direct)?;
    scene.size = (32, 32);
    let settings = |estimator, seed| RenderSettings { estimator, max_depth: scene.max_depth, seed };
    let reference = Reference::new(&render(&scene, &settings(Estimator::Reference, 7), 0..1024, &|| {})?);
    for estimator in [Estimator::Hwss, Estimator::Fwd, Estimator::Bwd] {
        let start = std::time::Instant::now();
        let film = render(&scene, &settings(estimator, 1), 0..32, &|| {})?;
        let e = reference.error(&film.mean());
        println!(
            "{estimator:>5}: 32 spp in {:.2} s, mean ΔE00 {:.2}, p95 ΔE00 {:.2}, rel MSE {:.2e}",
            start.elapsed().as_secs_f64(),
            e.mean_delta_e,
            e.p95_delta_e,
            e.rel_mse
        );
        film.srgb_image()?.write(&dir.join(format!("{estimator}.png")))?;
    }
    println!("previews in {}", dir.display());
    Ok(())
}
