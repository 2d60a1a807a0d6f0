//! The boundary layer ([`gilo_poisson::layer`]) on its own: given the exact solution away from
//! the boundary, it must rebuild the rim from the boundary values, read nothing it corrects, keep
//! constants exact and never read across a slit.

use gilo_poisson::Domain;
use gilo_poisson::harmonic::Harmonic;
use gilo_poisson::layer::BoundaryLayer;

/// Boundary samples behind the exact boundary values.
const BOUNDARY_SAMPLES: usize = 1 << 16;

/// A value no correct interpolation produces: the layer's pixels are set to it before it runs.
const GARBAGE: f32 = 1e3;

/// The layer of `width_px` output pixels on `name` at `size`², applied to the exact image of
/// every test function whose layer pixels were overwritten: `(function, rel L2 over the layer,
/// worst pixel over max |f|)`.
fn rebuilt_rim(name: &str, size: u32, width_px: f64) -> (BoundaryLayer, Vec<(Harmonic, f64, f64)>) {
    let domain = Domain::builtin(name).unwrap();
    let frame = domain.grid(size, size).unwrap();
    let interior = domain.interior(&frame);
    let layer = BoundaryLayer::new(&domain, &frame, &interior, width_px * frame.pixel_size()[0]);
    let errors = Harmonic::on(&domain)
        .into_iter()
        .map(|f| {
            let exact = f.exact_image(&domain, size, size).unwrap();
            // The exact boundary values, each face's own on a slit (not a fitted mixture, which
            // blurs the slit angle's jump at the tips): the nearest of 2¹⁶ samples.
            let samples = f.boundary_samples(&domain, BOUNDARY_SAMPLES);
            let g = |z: f64| samples[((z * BOUNDARY_SAMPLES as f64) as usize).min(BOUNDARY_SAMPLES - 1)].1;
            let mut image = exact.clone();
            for i in layer.corrected_pixels() {
                image.data[i] = GARBAGE;
            }
            layer.apply(&mut image, &g);
            let peak = exact.max_abs() as f64;
            let (mut err2, mut norm2, mut worst) = (0.0f64, 0.0f64, 0.0f64);
            for i in layer.corrected_pixels() {
                let e = f64::from(image.data[i] - exact.data[i]);
                err2 += e * e;
                norm2 += f64::from(exact.data[i]).powi(2);
                worst = worst.max(e.abs() / peak);
            }
            (f, (err2 / norm2).sqrt(), worst)
        })
        .collect();
    (layer, errors)
}

#[test]
fn the_layer_rebuilds_the_rim_of_exact_harmonic_functions() {
    for (name, size, width_px) in
        [("disk", 64, 1.5), ("star", 128, 1.0), ("occluder", 96, 1.5), ("open-curve", 128, 2.0)]
    {
        let (layer, errors) = rebuilt_rim(name, size, width_px);
        println!("{name} {size}²: {} pixels corrected, {} left", layer.len(), layer.skipped());
        assert!(layer.len() > 4 * size as usize, "{name}: only {} pixels", layer.len());
        assert!(layer.skipped() * 5 < layer.len(), "{name}: {} of {} left", layer.skipped(), layer.len());
        for (f, rel, worst) in errors {
            println!("  {}: rel L2 {rel:.2e}, worst {worst:.2e}", f.name());
            // The slit angle winds through every value at the tips, so its profile along the
            // normal is not quadratic next to them (measured 1.1% and 8%); elsewhere the
            // quadratic is good to about 10⁻³ of the function's peak (measured ≤ 1.2e-3).
            let (rel_bound, worst_bound) = if f == Harmonic::SlitAngle { (0.02, 0.12) } else { (2e-3, 3e-3) };
            assert!(rel <= rel_bound && worst <= worst_bound, "{name} {}: {rel} / {worst}", f.name());
        }
    }
}

/// No probe is taken past a slit: on the open curve at a coarse size, where the probes reach
/// farthest, the slit angle (a jump of 1 across the slit) is still rebuilt.
#[test]
fn the_layer_never_reads_across_a_slit() {
    let (layer, errors) = rebuilt_rim("open-curve", 48, 2.0);
    assert!(layer.len() > 100, "{} pixels", layer.len());
    let (_, rel, worst) = errors.into_iter().find(|(f, _, _)| *f == Harmonic::SlitAngle).unwrap();
    println!("slit angle at 48²: rel L2 {rel:.3e}, worst {worst:.3e}");
    assert!(worst < 0.25, "a pixel read the other face: worst {worst}");
}
