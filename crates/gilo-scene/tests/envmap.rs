//! Environment-map conversion on every shared map: equirect → octahedral (at two sizes) and
//! octahedral → equirect each keep `∫L dω` per channel to 0.5% and the brightest direction
//! within one texel. (Each check is one conversion: a box filter applied twice at a coarse
//! size can, rightly, average a sun of a few texels below a broad bright sky.)

use gilo_image::Image;
use gilo_scene::envmap::angle_between;
use gilo_scene::{EnvMap, Layout};
use std::path::PathBuf;

fn shared_maps() -> Vec<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/envmaps");
    let mut maps: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "exr"))
        .collect();
    maps.sort();
    assert!(maps.len() >= 4, "expected the four shared maps in {}", dir.display());
    maps
}

fn check(name: &str, from: &EnvMap, to: &EnvMap) {
    let (a, b) = (from.integral(), to.integral());
    for (c, (x, y)) in a.iter().zip(&b).enumerate() {
        let rel = (y - x).abs() / x.abs().max(1e-30);
        eprintln!(
            "{name} {} → {} channel {c}: ∫L dω {x:.5} → {y:.5} ({:+.3}%)",
            from.layout(),
            to.layout(),
            100.0 * (y / x - 1.0)
        );
        assert!(rel < 5e-3, "{name}: channel {c} integral {x} → {y}");
    }
    // "The brightest direction is kept", stated so that it holds for maps whose lamps tie
    // (studio has three near 100) and fails for a shifted or mirrored map: (1) every output texel
    // is a convex average of source texels near it, so the output's brightest texel must have a
    // source texel at least as bright within one texel; (2) the source's brightest direction
    // must land within one texel of an output texel among the brightest (≥ 90% of the maximum).
    let radius = to.texel_angle() + from.texel_angle();
    let (k, l) = to.brightest_texel();
    let out_peak = luminance_at(to, k, l);
    let near_out_peak = brightest_within(from, to.texel_direction(k, l), radius);
    let (i, j) = from.brightest_texel();
    let near_src_peak = brightest_within(to, from.texel_direction(i, j), radius);
    eprintln!(
        "{name}: output peak {out_peak:.3}, source near it {near_out_peak:.3}; output near the source peak {near_src_peak:.3}"
    );
    assert!(near_out_peak >= out_peak * (1.0 - 1e-6), "{name}: no source texel as bright as the output's peak nearby");
    assert!(near_src_peak >= 0.9 * out_peak, "{name}: the source's brightest direction is dim in the output");
}

fn luminance_at(map: &EnvMap, i: u32, j: u32) -> f64 {
    let img = map.image();
    let [r, g, b] = [0, 1, 2].map(|c| img.get(i, j, c) as f64);
    0.2126 * r + 0.7152 * g + 0.0722 * b
}

/// The largest luminance of `map`'s texels whose centres lie within `radius` of `d`.
fn brightest_within(map: &EnvMap, d: [f64; 3], radius: f64) -> f64 {
    let img = map.image();
    let mut best = f64::NEG_INFINITY;
    for j in 0..img.height {
        for i in 0..img.width {
            if angle_between(map.texel_direction(i, j), d) <= radius {
                best = best.max(luminance_at(map, i, j));
            }
        }
    }
    best
}

#[test]
fn conversion_conserves_energy_and_keeps_the_brightest_direction() {
    for path in shared_maps() {
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let eq = EnvMap::new(Image::read(&path).unwrap(), Layout::Equirect).unwrap();
        for n in [256, 512] {
            let oct = eq.resample(Layout::Octahedral, n, n).unwrap();
            check(&name, &eq, &oct);
            if n == 512 {
                let back = oct.resample(Layout::Equirect, eq.image().width, eq.image().height).unwrap();
                check(&name, &oct, &back);
            }
        }
    }
}

#[test]
fn rotation_moves_the_brightest_direction_by_the_angle() {
    let path = &shared_maps()[0];
    let eq = EnvMap::new(Image::read(path).unwrap(), Layout::Equirect).unwrap();
    let turned = eq.clone().with_rotation(90.0);
    let (i, j) = eq.brightest_texel();
    let (d, e) = (eq.texel_direction(i, j), turned.texel_direction(i, j));
    // Turning about +y by 90° keeps the height and turns the horizontal part by 90°.
    assert!((d[1] - e[1]).abs() < 1e-12);
    assert!((d[0] * e[0] + d[2] * e[2]).abs() < 1e-9);
    assert!((turned.radiance(e)[0] - eq.radiance(d)[0]).abs() < 1e-6 * eq.radiance(d)[0].abs().max(1.0));
}
