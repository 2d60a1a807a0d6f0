//! Colour science against published values: CIEDE2000 on Sharma, Wu and Dalal's (2005) test
//! pairs, CIELAB of the white, and linear sRGB of the D65 white.

use gilo_spectral::colour::{ciede2000, cmf_table, embedded_illuminant, xyz_to_lab, xyz_to_linear_srgb};
use gilo_spectral::dense::Grid;

#[test]
fn ciede2000_matches_sharma_2005_test_pairs() {
    // (L1, a1, b1), (L2, a2, b2), ΔE00 — pairs 1, 2, 3, 7, 17, 18, 19, 20 and 25 of the paper's table.
    let pairs: [([f64; 3], [f64; 3], f64); 9] = [
        ([50.0, 2.6772, -79.7751], [50.0, 0.0, -82.7485], 2.0425),
        ([50.0, 3.1571, -77.2803], [50.0, 0.0, -82.7485], 2.8615),
        ([50.0, 2.8361, -74.0200], [50.0, 0.0, -82.7485], 3.4412),
        ([50.0, 0.0, 0.0], [50.0, -1.0, 2.0], 2.3669),
        ([50.0, 2.5, 0.0], [73.0, 25.0, -18.0], 27.1492),
        ([50.0, 2.5, 0.0], [61.0, -5.0, 29.0], 22.8977),
        ([50.0, 2.5, 0.0], [56.0, -27.0, -3.0], 31.9030),
        ([50.0, 2.5, 0.0], [58.0, 24.0, 15.0], 19.4535),
        ([60.2574, -34.0099, 36.2677], [60.4626, -34.1751, 39.4387], 1.2644),
    ];
    for (a, b, want) in pairs {
        let got = ciede2000(a, b);
        assert!((got - want).abs() < 5e-5, "{a:?} vs {b:?}: {got} != {want}");
        assert!((ciede2000(b, a) - got).abs() < 1e-12, "ΔE00 is symmetric");
    }
    assert_eq!(ciede2000([40.0, 10.0, -5.0], [40.0, 10.0, -5.0]), 0.0);
}

#[test]
fn white_is_lab_100_and_d65_white_is_srgb_one() {
    let white = [0.95047, 1.0, 1.08883];
    let lab = xyz_to_lab(white, white);
    assert!((lab[0] - 100.0).abs() < 1e-12 && lab[1].abs() < 1e-12 && lab[2].abs() < 1e-12);
    // The D65 white from the embedded tables: its linear sRGB is (1, 1, 1) to the tables' precision.
    let grid = Grid::default();
    let cmf = cmf_table();
    let d65 = grid.sample_table(&embedded_illuminant("D65").unwrap(), 0);
    let xyz = [0, 1, 2].map(|c| grid.integrate(&grid.sample_table(&cmf, c), &d65));
    let rgb = xyz_to_linear_srgb(xyz.map(|v| v / xyz[1]));
    for v in rgb {
        assert!((v - 1.0).abs() < 5e-3, "D65 white in linear sRGB: {rgb:?}");
    }
}
