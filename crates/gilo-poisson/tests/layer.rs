//! The boundary layer ([`gilo_poisson::layer`]) on its own: given the exact solution away from
//! the boundary, it must rebuild the rim from the boundary values, read nothing it corrects, keep
//! constants exact and never read across a slit.

use gilo_poisson::Domain;
use gilo_poisson::harmonic::Harmonic;
use gilo_poisson::layer::{BoundaryLayer, CORNER_TURN, THIN_GAP_WIDTHS};

/// Boundary samples behind the exact boundary values.
const BOUNDARY_SAMPLES: usize = 1 << 16;

/// A value no correct interpolation produces: the layer's pixels are set to it before it runs.
const GARBAGE: f32 = 1e3;

/// The layer of `width_px` output pixels on `name` at `w × h`, applied to the exact image of
/// every test function whose layer pixels were overwritten (and whose pixels outside the domain
/// are NaN, which no tap may read): `(function, rel L2 over the layer, worst pixel over max |f|)`.
fn rebuilt_rim(name: &str, size: (u32, u32), width_px: f64) -> (BoundaryLayer, Vec<(Harmonic, f64, f64)>) {
    rebuilt_rim_of(&Domain::builtin(name).unwrap(), size, width_px)
}

/// [`rebuilt_rim`] on any domain.
fn rebuilt_rim_of(domain: &Domain, (w, h): (u32, u32), width_px: f64) -> (BoundaryLayer, Vec<(Harmonic, f64, f64)>) {
    let domain = domain.clone();
    let frame = domain.grid(w, h).unwrap();
    let interior = domain.interior(&frame);
    let pixel = frame.pixel_size()[0].abs().max(frame.pixel_size()[1].abs());
    let layer = BoundaryLayer::new(&domain, &frame, &interior, width_px * pixel);
    let errors = Harmonic::on(&domain)
        .into_iter()
        .map(|f| {
            let exact = f.exact_image(&domain, w, h).unwrap();
            // The exact boundary values, each face's own on a slit (not a fitted mixture, which
            // blurs the slit angle's jump at the tips): the nearest of 2¹⁶ samples.
            let samples = f.boundary_samples(&domain, BOUNDARY_SAMPLES);
            let g = |z: f64| samples[((z * BOUNDARY_SAMPLES as f64) as usize).min(BOUNDARY_SAMPLES - 1)].1;
            let mut image = exact.clone();
            for (v, _) in image.data.iter_mut().zip(&interior).filter(|(_, inside)| !**inside) {
                *v = f32::NAN;
            }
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
    // The star on a non-square grid too (its pixels are not square).
    for (name, size, width_px) in [
        ("disk", (64, 64), 1.5),
        ("star", (128, 128), 1.0),
        ("star", (200, 128), 1.0),
        ("occluder", (96, 96), 1.5),
        ("open-curve", (128, 128), 2.0),
    ] {
        let (layer, errors) = rebuilt_rim(name, size, width_px);
        println!("{name} {size:?}: {} pixels corrected, {} left", layer.len(), layer.skipped());
        assert!(layer.len() > 4 * size.0 as usize, "{name}: only {} pixels", layer.len());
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
    let (layer, errors) = rebuilt_rim("open-curve", (48, 48), 2.0);
    assert!(layer.len() > 100, "{} pixels", layer.len());
    let (_, rel, worst) = errors.into_iter().find(|(f, _, _)| *f == Harmonic::SlitAngle).unwrap();
    println!("slit angle at 48²: rel L2 {rel:.3e}, worst {worst:.3e}");
    assert!(worst < 0.25, "a pixel read the other face: worst {worst}");
}

/// The grid of [`two_walls`]: pixel centres at `−1 + (k + ½)/32`.
const WALLS_GRID: u32 = 64;

/// The centre of row or column `k` of [`WALLS_GRID`] over [−1, 1].
fn walls_centre(k: u32) -> f64 {
    -1.0 + (f64::from(k) + 0.5) * 2.0 / f64::from(WALLS_GRID)
}

/// A square with a square hole whose top edge passes 0.02 pixels below row 40's centres and a
/// slit 0.1 pixels above that edge, so row 40's pixels see the edge as their closest boundary
/// and their normal crosses the slit; and a vertical slit through column 50's centres.
fn two_walls() -> Domain {
    let px = 2.0 / f64::from(WALLS_GRID);
    let edge = walls_centre(40) - 0.02 * px;
    let slit = edge + 0.1 * px;
    let column = walls_centre(50);
    let json = format!(
        r#"{{"curves": [
            {{"points": [[-1, -1], [1, -1], [1, 1], [-1, 1]], "closed": true}},
            {{"points": [[-0.6, -0.6], [0.6, -0.6], [0.6, {edge}], [-0.6, {edge}]], "closed": true}},
            {{"points": [[-0.5, {slit}], [0.5, {slit}]]}},
            {{"points": [[{column}, -0.9], [{column}, -0.7]]}}
        ]}}"#
    );
    Domain::from_json_str(&json).unwrap()
}

/// A wall the normal crosses close to the boundary is found by the segment's clearance, though
/// each probe is far enough from it; a pixel centre on a slit takes its boundary value, and no
/// zero-weight tap reads a NaN.
#[test]
fn the_layer_never_reads_past_a_wall_across_its_normal_and_takes_boundary_values_on_it() {
    let domain = two_walls();
    let frame = domain.grid(WALLS_GRID, WALLS_GRID).unwrap();
    let interior = domain.interior(&frame);
    let layer = BoundaryLayer::new(&domain, &frame, &interior, frame.pixel_size()[0]);
    let slit = walls_centre(40) + 0.08 * frame.pixel_size()[0];
    // 1000 past the horizontal slit, 0 below it, NaN in the hole and at pixel 0: a corner of
    // the layer, which no tap reads (it is in the layer), so only the unused, zero-weight taps
    // of an on-boundary pixel could.
    let mut image = gilo_image::Image::zeros(WALLS_GRID, WALLS_GRID, 1);
    for (i, v) in image.data.iter_mut().enumerate() {
        let [x, y] = frame.centre_of(i);
        *v = if !interior[i] {
            f32::NAN
        } else if y > slit && x.abs() < 0.5 {
            1e3
        } else {
            0.0
        };
    }
    image.data[0] = f32::NAN;
    let g = |z: f64| z;
    layer.apply(&mut image, &g);
    let corrected: Vec<usize> = layer.corrected_pixels().collect();
    for &i in &corrected {
        assert!(image.data[i].is_finite(), "pixel {i} read a NaN");
    }
    // Row 40 under the slit: kept at 0 or interpolated from its own side, never from the 1000s.
    let row: Vec<usize> = (0..WALLS_GRID)
        .map(|c| (40 * WALLS_GRID + c) as usize)
        .filter(|&i| interior[i] && frame.centre_of(i)[0].abs() < 0.45)
        .collect();
    assert!(!row.is_empty());
    for &i in &row {
        assert!(image.data[i].abs() <= 1.0, "pixel {i} under the slit read past it: {}", image.data[i]);
    }
    // Column 50 on the vertical slit, away from its tips: exactly the boundary value.
    let on_slit: Vec<usize> = (0..WALLS_GRID)
        .map(|r| (r * WALLS_GRID + 50) as usize)
        .filter(|&i| (-0.88..-0.72).contains(&frame.centre_of(i)[1]))
        .collect();
    assert!(on_slit.len() >= 4, "{} pixels on the slit", on_slit.len());
    for &i in &on_slit {
        assert!(corrected.contains(&i), "pixel {i} on the slit is not corrected");
        let z = domain.closest_point(frame.centre_of(i)).z;
        assert_eq!(image.data[i], g(z) as f32, "pixel {i} on the slit");
    }
}

/// The channel `[−1, 1] × [0, rows·px]`, whose bounding box a grid of `rows` rows covers with
/// pixels `px` high.
fn channel(rows: u32, px: f64) -> Domain {
    let top = f64::from(rows) * px;
    let json = format!(r#"{{"curves": [{{"points": [[-1, 0], [1, 0], [1, {top}], [-1, {top}]], "closed": true}}]}}"#);
    Domain::from_json_str(&json).unwrap()
}

/// Overwrites the layer's pixels of a linear function's exact image and checks that the layer
/// rebuilds them from its boundary values (a line across a channel is exact).
fn assert_rebuilds_a_linear_function(domain: &Domain, frame: &gilo_image::Frame, layer: &BoundaryLayer) {
    let u = |p: [f64; 2]| 0.3 + 2.0 * p[1] - 0.5 * p[0];
    let mut image = gilo_image::Image::zeros(frame.width, frame.height, 1);
    for (i, v) in image.data.iter_mut().enumerate() {
        *v = u(frame.centre_of(i)) as f32;
    }
    let exact = image.clone();
    for i in layer.corrected_pixels() {
        image.data[i] = GARBAGE;
    }
    layer.apply(&mut image, &|z| u(domain.point_at(z)));
    for i in layer.corrected_pixels() {
        assert!((image.data[i] - exact.data[i]).abs() < 1e-5, "pixel {i}: {} for {}", image.data[i], exact.data[i]);
    }
}

/// Narrow channels, where a function linear across the channel must be rebuilt exactly.
/// - 6 pixels high: a pixel by one wall finds its first probe (2.5 pixels out) clear of the other
///   wall and its second (3.5 out) too close to it, so it takes the line through the first.
/// - 3 pixels high: the first probe is too close to the other wall too, so the pixel takes the
///   line between the two walls' values (a gap). Only the two end columns may be left, whose
///   closest wall is a channel's end.
#[test]
fn the_layer_falls_back_to_lines_in_narrow_channels() {
    let (size, px) = (64u32, 2.0 / 64.0);
    for rows in [6u32, 3] {
        // The bounding box is the channel's: y from 0 to `rows` pixels of 2/64, over 64 columns.
        let domain = channel(rows, px);
        let frame = domain.grid(size, rows).unwrap();
        let interior = domain.interior(&frame);
        let layer = BoundaryLayer::new(&domain, &frame, &interior, px);
        println!(
            "{rows} rows: {} corrected, {} by the line, {} across the gap, {} left",
            layer.len(),
            layer.linear(),
            layer.gaps(),
            layer.skipped()
        );
        let by_kind = if rows == 6 { layer.linear() } else { layer.gaps() };
        assert!(by_kind >= size as usize, "{rows} rows: {by_kind} pixels by the expected line");
        assert!(layer.skipped() <= 2 * rows as usize, "{rows} rows: {} left", layer.skipped());
        assert_rebuilds_a_linear_function(&domain, &frame, &layer);
    }
}

/// A channel narrower than [`THIN_GAP_WIDTHS`] layer widths: its pixels beyond the layer take
/// the line between the walls too, so a function linear across it is rebuilt exactly there as
/// well. 5 pixels high with a layer of 2 pixels: rows 0, 1, 3 and 4 are the layer's (their first
/// probe, 3.5 pixels out, is too close to the other wall), and row 2 is a thin gap's.
#[test]
fn pixels_beyond_the_layer_in_a_thin_gap_take_the_line_between_the_walls() {
    let (size, rows, px) = (64u32, 5u32, 2.0 / 64.0);
    let domain = channel(rows, px);
    let frame = domain.grid(size, rows).unwrap();
    let interior = domain.interior(&frame);
    let layer = BoundaryLayer::new(&domain, &frame, &interior, 2.0 * px);
    assert!(2.0 * 2.0 * THIN_GAP_WIDTHS > f64::from(rows) * 2.0, "the channel is a thin gap");
    let middle: Vec<usize> = (2..size as usize - 2).map(|i| 2 * size as usize + i).collect();
    let corrected: std::collections::HashSet<usize> = layer.corrected_pixels().collect();
    assert!(middle.iter().all(|i| corrected.contains(i)), "the middle row is corrected");
    assert!(layer.thin_gaps() >= middle.len(), "{} thin-gap pixels", layer.thin_gaps());
    assert_rebuilds_a_linear_function(&domain, &frame, &layer);
    // A channel wider than the threshold keeps its middle as the kernel gives it.
    let domain = channel(2 * rows, px);
    let frame = domain.grid(size, 2 * rows).unwrap();
    let layer = BoundaryLayer::new(&domain, &frame, &domain.interior(&frame), 2.0 * px);
    assert_eq!(layer.thin_gaps(), 0, "a channel of 10 pixels is no thin gap for a layer of 2");
}

/// A closed polygon of `points` (JSON pairs).
fn polygon(points: &str) -> Domain {
    Domain::from_json_str(&format!(r#"{{"curves": [{{"points": {points}, "closed": true}}]}}"#)).unwrap()
}

/// Only sharp convex vertices are corners: none on the smooth built-ins, the square's four on
/// the domains inside it (the occluder's wall is a hole, so its corners are reflex), and five of
/// an L-shape's six.
#[test]
fn convex_corners_are_the_sharp_vertices_the_domain_lies_inside() {
    // The star's and the octopus's arm tips are vertices where their polygons turn by more than
    // 20° (the star's 2048-gon by 23°, its tips' radius of curvature 0.007), but their edges are
    // shorter than a pixel at 128², so no pixel has its feet on both and takes the rule.
    for (name, count) in [("disk", 0), ("star", 8), ("octopus", 24), ("square", 4), ("occluder", 4), ("open-curve", 4)]
    {
        let domain = Domain::builtin(name).unwrap();
        assert_eq!(domain.convex_corners(CORNER_TURN).len(), count, "{name}");
        let frame = domain.grid(128, 128).unwrap();
        let layer = BoundaryLayer::new(&domain, &frame, &domain.interior(&frame), frame.pixel_size()[0]);
        let expected = if count == 4 { 1 } else { 0 };
        assert_eq!(layer.corners().min(1), expected, "{name}: {} corner pixels", layer.corners());
    }
    let l_shape = polygon("[[-1, -1], [1, -1], [1, 0], [0, 0], [0, 1], [-1, 1]]");
    let corners = l_shape.convex_corners(CORNER_TURN);
    assert_eq!(corners.len(), 5);
    assert!(corners.iter().all(|c| c.vertex != [0.0, 0.0]), "the reflex vertex is no corner");
    // Clockwise, the same corners.
    let clockwise = polygon("[[-1, 1], [0, 1], [0, 0], [1, 0], [1, -1], [-1, -1]]");
    assert_eq!(clockwise.convex_corners(CORNER_TURN).len(), 5);
    // The feet's z: walking away from the vertex along each edge.
    let square = Domain::builtin("square").unwrap();
    for c in square.convex_corners(CORNER_TURN) {
        for k in 0..2 {
            let foot = [c.vertex[0] + 0.25 * c.edges[k][0], c.vertex[1] + 0.25 * c.edges[k][1]];
            let z = c.z_along(k, 0.25);
            let at = square.point_at(z);
            assert!(
                (at[0] - foot[0]).hypot(at[1] - foot[1]) < 1e-12,
                "corner {:?} edge {k}: {at:?} for {foot:?}",
                c.vertex
            );
        }
        let v = square.point_at(c.z_at_vertex());
        assert!((v[0] - c.vertex[0]).hypot(v[1] - c.vertex[1]) < 1e-12);
    }
}

/// Near a convex corner both probes are too close to the other edge, so those layer pixels were
/// left as the kernel gave them (on the shipped open curve the worst pixel of Re (x+iy)³, 6.1%
/// of the peak, was a square's corner). The corner rule rebuilds them from g on the two edges:
/// exactly for a linear function, and a harmonic one to a few 10⁻³ of its peak, on shapes no
/// kernel was fitted to (an L-shape with a reflex corner and a triangle of 30°, 60° and 90°).
/// At the square's corners at 64² the worst layer pixel of Re (x+iy)³ went from 2.1e-3 (by the
/// normal's line) to 4.4e-4; the triangle's 30° corner, where the rule reaches farthest
/// (twice its probe's distance, 1/sin 30° first probes), reads 6.1e-3.
#[test]
fn the_layer_rebuilds_convex_corners_from_the_two_edges() {
    // The triangle's grid has square pixels over its 2 × 1.155 bounding box.
    let shapes = [
        ("square", Domain::builtin("square").unwrap(), (64, 64)),
        ("L-shape", polygon("[[-1, -1], [1, -1], [1, 0], [0, 0], [0, 1], [-1, 1]]"), (64, 64)),
        ("triangle", polygon("[[-1, -1], [1, -1], [-1, 0.1547005383792515]]"), (64, 37)),
    ];
    for (name, domain, size) in shapes {
        let worst_bound = if name == "triangle" { 8e-3 } else { 1e-3 };
        let (layer, errors) = rebuilt_rim_of(&domain, size, 1.5);
        println!("{name}: {} pixels corrected, {} at corners, {} left", layer.len(), layer.corners(), layer.skipped());
        assert!(layer.corners() >= 4, "{name}: {} corner pixels", layer.corners());
        assert!(layer.skipped() * 20 < layer.len(), "{name}: {} of {} left", layer.skipped(), layer.len());
        for (f, rel, worst) in errors {
            println!("  {}: rel L2 {rel:.2e}, worst {worst:.2e}", f.name());
            assert!(rel <= 2e-3 && worst <= worst_bound, "{name} {}: {rel} / {worst}", f.name());
        }
        let frame = domain.grid(size.0, size.1).unwrap();
        assert_rebuilds_a_linear_function(&domain, &frame, &layer);
    }
}
