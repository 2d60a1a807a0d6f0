//! WoS throughput on the built-in domains: `cargo run --release -p gilo-poisson --example
//! wos_throughput -- [W] [BINS] [WALKS] [DOMAIN...]` (defaults 64, 64, 2000, disk star).

use gilo_poisson::{Domain, reference};
use std::time::Instant;

fn main() -> gilo_core::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let num = |i: usize, d: u32| args.get(i).and_then(|a| a.parse().ok()).unwrap_or(d);
    let (w, bins, walks) = (num(0, 64), num(1, 64), num(2, 2000));
    let names: Vec<&str> =
        if args.len() > 3 { args[3..].iter().map(String::as_str).collect() } else { vec!["disk", "star"] };
    for name in names {
        let d = Domain::load(name)?;
        let start = Instant::now();
        let r = reference::harmonic_measure(&d, w, w, bins as usize, walks, 1)?;
        let seconds = start.elapsed().as_secs_f64();
        let s = r.counts;
        println!(
            "{name}: {w}x{w}x{bins}, {walks} walks/pixel, {} interior pixels: {:.2} s, {:.3e} walks/s, {:.1} steps/walk, {} capped",
            s.pixels,
            seconds,
            s.walks as f64 / seconds,
            s.steps_per_walk(),
            s.capped
        );
    }
    Ok(())
}
