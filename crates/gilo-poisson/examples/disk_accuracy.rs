//! A disk kernel's relative L2 error against the closed form over r ≤ 0.95, on the held-out
//! boundary values, on spikes at the axes and across the wrap, and on narrower spikes (σ 0.012
//! and 0.006), at several output
//! sizes: `cargo run --release -p gilo-poisson --example disk_accuracy -- KERNEL [SIZE...]`
//! (default sizes 64 128 256).

use gilo_poisson::boundary::{SpanValues, held_out_cases, narrow_spike_cases, spike_cases};
use gilo_poisson::solve::{SolveSettings, solve};
use gilo_poisson::{Domain, disk};
use gilo_raster::render::Backend;

fn main() -> gilo_core::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(file) = args.first() else {
        eprintln!("usage: disk_accuracy KERNEL [SIZE...]");
        std::process::exit(2);
    };
    let kernel = gilo_core::io::read_mixture(std::path::Path::new(file))?;
    let sizes: Vec<u32> =
        if args.len() > 1 { args[1..].iter().filter_map(|a| a.parse().ok()).collect() } else { vec![64, 128, 256] };
    let domain = Domain::builtin("disk")?;
    let cases = [held_out_cases()?, spike_cases()?, narrow_spike_cases()?].concat();
    print!("{:<16}", "case");
    sizes.iter().for_each(|s| print!("{:>10}", format!("{s}²")));
    println!();
    for (name, g) in &cases {
        print!("{name:<16}");
        let values = SpanValues::new(g, &domain.z_spans())?;
        for &size in &sizes {
            let f = |z: f64| values.eval(z);
            let exact = disk::closed_form_image(&f, size, size)?;
            let s = solve(&kernel, g, &domain, (size, size), &SolveSettings::exact(Backend::Cpu))?;
            print!("{:>9.2}%", 100.0 * disk::rel_l2_within(&s.image, &exact, 0.95)?);
        }
        println!();
    }
    Ok(())
}
