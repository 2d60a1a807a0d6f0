//! Reading measured materials: the BFC-450 format, CSV matrices and the rank-1 model, with
//! malformed input giving clean errors; the cleaned continuous operator.

use gilo_spectral::bispectral::{Bispectral, parse_bfc, parse_matrix_csv};
use gilo_spectral::measured::MeasuredOperator;

const HERPIORA: &str = include_str!("../data/HERPIORA.BFC");

fn herpiora() -> Bispectral {
    parse_bfc("HERPIORA".into(), HERPIORA).unwrap()
}

#[test]
fn bfc_450_file_reads_as_emission_rows_by_excitation_columns() {
    let m = herpiora();
    assert_eq!((m.emission.len(), m.excitation.len()), (41, 49));
    assert_eq!((m.emission[0], m.excitation[0], m.excitation_step()), (380.0, 300.0, 10.0));
    // The first row's diagonal entry (λo = λi = 380 nm) is the file's ninth value.
    let diag = m.diagonal();
    assert_eq!(diag.len(), 41);
    assert_eq!(diag[0], (380.0, 0.0430503));
}

#[test]
fn malformed_bfc_files_give_errors_not_panics() {
    let lines: Vec<&str> = HERPIORA.lines().collect();
    let header = lines.iter().position(|l| l.starts_with("r:c:")).unwrap();
    let join = |v: &[&str]| v.join("\n");
    let mut no_values = lines.clone();
    no_values[header + 3] = "400";
    let nan_row = lines[header + 2].replacen("0.", "nan", 1);
    let mut with_nan = lines.clone();
    with_nan[header + 2] = &nan_row;
    let mut bad_grid = lines.clone();
    bad_grid[header - 1] = "380\t780\t10\t49\t300";
    let mut endless_grid = lines.clone();
    endless_grid[header - 1] = "380\t1e300\t1e-300\t49\t300\t10";
    let cases = [
        ("truncated", join(&lines[..header + 10])),
        ("no header", join(&lines[..header])),
        ("short row", join(&no_values)),
        ("NaN", join(&with_nan)),
        ("bad grid line", join(&bad_grid)),
        ("endless grid", join(&endless_grid)),
        ("empty", String::new()),
        ("binary", "\u{0}\u{1}r:c:\u{7}".into()),
    ];
    for (what, text) in cases {
        assert!(parse_bfc("x".into(), &text).is_err(), "{what} was accepted");
    }
}

#[test]
fn csv_matrix_reads_the_same_material_as_its_bfc() {
    let m = herpiora();
    let csv = m.to_csv();
    let c = parse_matrix_csv("HERPIORA".into(), &csv).unwrap();
    assert_eq!((c.emission, c.excitation, c.values), (m.emission.clone(), m.excitation.clone(), m.values.clone()));
    assert!(parse_matrix_csv("x".into(), &csv.replacen("0.0430503", "NaN", 1)).is_err());
    let missing: String = csv.lines().take(100).collect::<Vec<_>>().join("\n");
    assert!(parse_matrix_csv("x".into(), &missing).is_err(), "an incomplete grid must be rejected");
    // 2000 rows on a diagonal name a 2000×2000 grid: refused before 4M cells are allocated.
    let sparse: String = (0..2000).map(|k| format!("{0},{0},0.5\n", 300.0 + 0.25 * k as f64)).collect();
    let e = parse_matrix_csv("x".into(), &sparse).unwrap_err().to_string();
    assert!(e.contains("2000 rows"), "{e}");
}

#[test]
fn rank1_model_materialises_q_e_a_plus_reflectance() {
    let d = std::env::temp_dir().join(format!("gilo-rank1-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    let p = d.join("model.json");
    std::fs::write(
        &p,
        r#"{"absorption": [[350, 0.0], [400, 0.8], [450, 0.0]], "emission": [[450, 0.0], [500, 1.0], [550, 0.0]],
            "quantum_yield": 0.6, "reflectance": [[350, 0.5], [780, 0.5]], "step": 5}"#,
    )
    .unwrap();
    let m = Bispectral::read(&p).unwrap();
    let op = MeasuredOperator::new(&m);
    assert!((op.reflectance(600.0) - 0.5).abs() < 1e-12);
    // ∫ k(λo, 400) dλo = q · a(400) = 0.48 (the emission is normalised).
    let mass: f64 = (0..=2000).map(|k| op.density(350.0 + k as f64 * 0.25, 400.0) * 0.25).sum();
    assert!((mass - 0.48).abs() < 2e-3, "{mass}");
    // Nothing is emitted at shorter wavelengths than the Stokes tolerance allows.
    assert_eq!(op.density(420.0, 440.0), 0.0);
    std::fs::write(
        &p,
        r#"{"absorption": [[400, 1]], "emission": [[500, 1]], "quantum_yield": 2, "reflectance": [[400, 1]]}"#,
    )
    .unwrap();
    assert!(Bispectral::read(&p).is_err());
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn cleaning_clamps_noise_and_empties_the_anti_stokes_side() {
    let op = MeasuredOperator::new(&herpiora());
    for k in 0..400 {
        let (lo, li) = (380.0 + k as f64, 300.0 + (k * 7 % 480) as f64);
        let v = op.density(lo, li);
        assert!(v >= 0.0 && v.is_finite());
        // Bilinear interpolation reaches one cell (10 nm) further along each axis.
        if lo < li - 30.0 {
            assert_eq!(v, 0.0, "anti-Stokes density at ({lo}, {li})");
        }
    }
    assert!(op.off_mass() > 1.0, "HERPIORA fluoresces");
}
