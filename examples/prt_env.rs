//! Environment fits (`gilo prt env` as a library): three synthetic maps the fit was not tuned on
//! (a night sky, a sunrise on the equirect seam, an interior) and any equirect maps given as
//! arguments, each fitted with N = 3, 20, 40 and 100 lobes over the octahedral square. Prints a
//! markdown table: the energy error per channel after and before the linear weight solve, the
//! distance of the brightest texel, the relative L2 on the fit grid and the time.
//!
//! Run with `cargo run --release --example prt_env [-- MAP.exr ..]`.

use gilo_core::Result;
use gilo_image::Image;
use gilo_prt::envfit::{EnvFitOptions, fit_env};
use gilo_prt::synthetic_env::{interior, night_sky, sunrise};
use std::time::Instant;

fn main() -> Result<()> {
    let mut maps: Vec<(String, Image)> =
        vec![("night sky".into(), night_sky()?), ("sunrise".into(), sunrise()?), ("interior".into(), interior()?)];
    for path in std::env::args().skip(1) {
        let image = Image::read(std::path::Path::new(&path))?;
        maps.push((path, image));
    }
    let percent = |e: [f64; 3]| e.map(|v| format!("{:+.2e}", 100.0 * v)).join(" / ");
    println!("| map | N | energy error % (R/G/B) | before the weight solve % | brightest Δ texels | rel L2 | s |");
    println!("|---|---|---|---|---|---|---|");
    for (name, image) in &maps {
        for n in [3, 20, 40, 100] {
            let start = Instant::now();
            let fit = fit_env(image, 0.0, &EnvFitOptions::new(n), &mut |_| {})?;
            let s = &fit.stats;
            println!(
                "| {name} | {n} | {} | {} | {:.2}{} | {:.3} | {:.1} |",
                percent(s.energy_error),
                percent(s.energy_error_before_weight_solve),
                s.brightest_distance_texels,
                if s.pinned_brightest { " (pinned)" } else { "" },
                s.rel_l2,
                start.elapsed().as_secs_f64()
            );
        }
    }
    Ok(())
}
