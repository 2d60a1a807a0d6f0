//! The spectral path tracer against independent references: the exact closed forms against the
//! dense 5 nm reference path by path, the stochastic estimators' means against it within 4
//! standard errors, the same bits for any thread count, and scene files that must be refused.

use gilo_spectral::render::estimator::Estimator;
use gilo_spectral::render::film::{Film, RenderSettings, render};
use gilo_spectral::render::material::Observer;
use gilo_spectral::render::scene::Scene;
use gilo_spectral::render::upsample::{fit_coefficients, sigmoid_polynomial};
use gilo_spectral::render::wavelengths::{VISIBLE_RANGE, sample_visible, visible_pdf};
use std::path::{Path, PathBuf};

fn tiny() -> Scene {
    Scene::read(&Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/tiny_scene.json")).unwrap()
}

fn film(scene: &Scene, estimator: Estimator, seed: u64, spp: u32) -> Film {
    let settings = RenderSettings { estimator, max_depth: scene.max_depth, seed };
    render(scene, &settings, 0..spp, &|| {}).unwrap()
}

#[test]
fn exact_closed_forms_equal_the_dense_reference_on_every_path() {
    let scene = tiny();
    let reference = film(&scene, Estimator::Reference, 3, 4);
    let peak = reference.sum.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(peak > 0.0);
    for e in [Estimator::Fwd, Estimator::Bwd, Estimator::FwdTranspose] {
        let f = film(&scene, e, 3, 4);
        for (a, b) in f.sum.iter().flatten().zip(reference.sum.iter().flatten()) {
            // The 5 nm Riemann sum of smooth Gaussians agrees with the exact integral closely.
            assert!((a - b).abs() <= 2e-4 * peak, "{e}: {a} vs reference {b}");
        }
    }
}

#[test]
fn stochastic_estimators_are_unbiased_against_the_reference() {
    let scene = tiny();
    const SEEDS: u64 = 200;
    const SPP: u32 = 32;
    let references: Vec<Vec<[f64; 3]>> =
        (0..SEEDS).map(|s| film(&scene, Estimator::Reference, s, SPP).mean()).collect();
    for e in [Estimator::Hwss, Estimator::FwdMc, Estimator::BwdMc] {
        // Same seed, same geometric paths: the paired difference carries the wavelength noise only.
        let diffs: Vec<Vec<[f64; 3]>> = (0..SEEDS)
            .map(|s| {
                let m = film(&scene, e, s, SPP).mean();
                m.iter().zip(&references[s as usize]).map(|(a, b)| std::array::from_fn(|c| a[c] - b[c])).collect()
            })
            .collect();
        // Every pixel, then the image total (√pixels smaller errors), within 4 standard errors.
        let pixels = diffs[0].len();
        let mut noisy = 0;
        for p in (0..pixels).map(Some).chain([None]) {
            for c in 0..3 {
                let at = |v: &Vec<[f64; 3]>| p.map_or_else(|| v.iter().map(|x| x[c]).sum(), |p| v[p][c]);
                let d: Vec<f64> = diffs.iter().map(at).collect();
                let mean = d.iter().sum::<f64>() / SEEDS as f64;
                let var = d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (SEEDS - 1) as f64;
                let se = (var / SEEDS as f64).sqrt();
                let level = references.iter().map(|r| at(r).abs()).sum::<f64>() / SEEDS as f64;
                assert!(mean.abs() <= 4.0 * se + 1e-9 * level, "{e}, pixel {p:?}, channel {c}: bias {mean} ± {se}");
                noisy += usize::from(se > 1e-6 * level);
            }
        }
        assert!(noisy > 0, "{e} shows no wavelength noise at all: the test would not see a bias");
    }
}

#[test]
fn same_bits_for_any_thread_count() {
    let scene = tiny();
    for e in [Estimator::Hwss, Estimator::FwdMc] {
        let run = |threads| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| film(&scene, e, 9, 3))
        };
        let one = run(1);
        assert_eq!(one, run(3), "{e}");
        assert!(one.sum.iter().flatten().any(|v| *v != 0.0));
    }
}

#[test]
fn visible_wavelength_sampling_inverts_its_cdf() {
    // The pdf integrates to 1 (midpoint rule at 0.01 nm), and sample_visible(u) has CDF u.
    let (lo, hi) = (VISIBLE_RANGE[0], VISIBLE_RANGE[1]);
    let n = 47_000;
    let h = (hi - lo) / n as f64;
    let mut cdf = 0.0;
    let mut checked = 0;
    for k in 0..n {
        let l = lo + (k as f64 + 0.5) * h;
        cdf += visible_pdf(l) * h;
        if k % 4700 == 4699 {
            let end = lo + (k + 1) as f64 * h;
            assert!((sample_visible(cdf) - end).abs() < 1e-3, "CDF {cdf} → {} nm, expected {end}", sample_visible(cdf));
            checked += 1;
        }
    }
    assert!((cdf - 1.0).abs() < 1e-6, "∫ p = {cdf}");
    assert_eq!(checked, 10);
}

#[test]
fn upsampled_albedos_reproduce_their_colour() {
    let obs = Observer::new().unwrap();
    for rgb in [[0.5, 0.5, 0.5], [0.8, 0.2, 0.1], [0.1, 0.4, 0.7]] {
        let (c, residual) = fit_coefficients(rgb).unwrap();
        assert!(residual < 1e-4, "{rgb:?}: residual {residual}");
        // Independent check: the colour of r under D65 by the 1 nm tables.
        let cmf = gilo_spectral::colour::cmf_table();
        let d65 = gilo_spectral::colour::embedded_illuminant("D65").unwrap();
        let (mut xyz, mut white) = ([0.0; 3], 0.0);
        for (i, &l) in cmf.lambda.iter().enumerate() {
            let e = d65.value(0, l);
            (0..3).for_each(|k| xyz[k] += cmf.columns[k][i] * e * sigmoid_polynomial(c, l));
            white += cmf.columns[1][i] * e;
        }
        let got = gilo_spectral::colour::xyz_to_linear_srgb(xyz.map(|v| v / white));
        for k in 0..3 {
            assert!((got[k] - rgb[k]).abs() < 0.01, "{rgb:?} → {got:?}");
        }
    }
    assert!(obs.at(555.0)[1] > 0.0);
    assert!(fit_coefficients([1.2, 0.0, 0.0]).is_err());
}

/// Writes `tiny_scene.json` with `edit` applied under a temporary directory beside copies of
/// nothing else (paths point back into the crate), returning the file.
fn edited(name: &str, edit: impl Fn(&mut serde_json::Value)) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("gilo-spectral-scene-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/tiny_scene.json");
    let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(&src).unwrap()).unwrap();
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/scenes");
    for m in ["orange", "yellow"] {
        let file = if m == "orange" { "herpiora.json" } else { "textyell.json" };
        v["materials"][m]["operator"] = data.join(file).display().to_string().into();
    }
    edit(&mut v);
    let path = dir.join("scene.json");
    std::fs::write(&path, serde_json::to_vec(&v).unwrap()).unwrap();
    path
}

/// An edit of the scene's JSON.
type Edit = Box<dyn Fn(&mut serde_json::Value)>;

#[test]
fn bad_scene_files_are_refused_naming_the_file() {
    let cases: Vec<(&str, Edit, &str)> = vec![
        ("mesh", Box::new(|v| v["objects"][0]["shape"] = serde_json::json!({"mesh": "missing.obj"})), "missing.obj"),
        ("material", Box::new(|v| v["objects"][1]["material"] = "chalk".into()), "chalk"),
        (
            "negative",
            Box::new(|v| v["lights"][0]["emission"] = serde_json::json!({"gaussians": [[-1, 450, 10]]})),
            "negative",
        ),
        ("sigma", Box::new(|v| v["lights"][0]["emission"] = serde_json::json!({"gaussians": [[1, 450, 0]]})), "σ"),
        ("scale", Box::new(|v| v["environment"]["scale"] = (-2.0).into()), "scale"),
        ("unknown", Box::new(|v| v["camera"]["zoom"] = 2.into()), "zoom"),
    ];
    for (name, edit, needle) in cases {
        let path = edited(name, edit);
        let err = Scene::read(&path).err().unwrap_or_else(|| panic!("{name}: accepted")).to_string();
        assert!(err.contains("scene.json"), "{name}: {err}");
        assert!(err.contains(needle), "{name}: {err}");
    }
    // NaN is not JSON; a NaN vertex in a mesh file is refused by the mesh loader.
    let nan = edited("nan", |_| {});
    let text = std::fs::read_to_string(&nan).unwrap().replace("\"scale\":0.5", "\"scale\":NaN");
    std::fs::write(&nan, text).unwrap();
    assert!(Scene::read(&nan).err().unwrap().to_string().contains("scene.json"));
    let dir = nan.parent().unwrap();
    std::fs::write(dir.join("nan.obj"), "v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n").unwrap();
    let path = edited("nanmesh", |v| v["objects"][0]["shape"] = serde_json::json!({"mesh": "nan.obj"}));
    std::fs::copy(dir.join("nan.obj"), path.parent().unwrap().join("nan.obj")).unwrap();
    let err = Scene::read(&path).err().unwrap().to_string();
    assert!(err.contains("nan.obj") && err.contains("scene.json"), "{err}");
}

/// A scene file in a temporary folder, from JSON text.
fn scene_from(name: &str, text: serde_json::Value) -> Scene {
    let dir = std::env::temp_dir().join(format!("gilo-spectral-analytic-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("scene.json");
    std::fs::write(&path, serde_json::to_vec(&text).unwrap()).unwrap();
    Scene::read(&path).unwrap()
}

/// `[X, Y, Z] = ∫ cmf(λ) r(λ) L(λ) dλ` for Gaussian r and L, by the 1 nm rule.
fn reflected_xyz(scene: &Scene, r: [f64; 3], l: [f64; 3]) -> [f64; 3] {
    let g = |x: f64, [w, m, s]: [f64; 3]| w * (-0.5 * ((x - m) / s).powi(2)).exp() / (s * std::f64::consts::TAU.sqrt());
    let mut xyz = [0.0; 3];
    for k in 0..=1200 {
        let x = 100.0 + k as f64;
        let c = scene.observer.at(x);
        (0..3).for_each(|i| xyz[i] += c[i] * g(x, r) * g(x, l));
    }
    xyz
}

/// Checks a one-pixel render's mean against `expected` within 4 standard errors (and 1e-9).
fn check_pixel(scene: &Scene, estimator: Estimator, spp: u32, expected: [f64; 3], what: &str) {
    let f = film(scene, estimator, 5, spp);
    let (mean, se) = (f.mean()[0], f.srgb_standard_error()[0]);
    let (m, e) = (gilo_spectral::colour::xyz_to_linear_srgb(mean), gilo_spectral::colour::xyz_to_linear_srgb(expected));
    for c in 0..3 {
        assert!(se[c] > 0.0, "{what}: no noise at all");
        assert!(
            (m[c] - e[c]).abs() <= 4.0 * se[c] + 1e-9,
            "{what} {estimator}: sRGB {m:?} vs analytic {e:?} (se {se:?})"
        );
    }
}

#[test]
fn a_diffuse_plane_under_a_uniform_environment_reflects_r_times_l() {
    // An unoccluded plane under radiance L: L_o = r L, from both MIS strategies together.
    let (r, l) = ([300.0, 580.0, 120.0], [400.0, 520.0, 90.0]);
    let scene = scene_from(
        "environment",
        serde_json::json!({
            "camera": {"eye": [0, 1, 1], "target": [0, 0, 0], "fov_y_deg": 0.5, "width": 1, "height": 1},
            "max_depth": 1,
            "materials": {"m": {"reflectance": {"gaussians": [r]}}},
            "objects": [{"shape": {"quad": {"corner": [-50, 0, -50], "u": [0, 0, 100], "v": [100, 0, 0]}}, "material": "m"}],
            "environment": {"gaussians": [l]}
        }),
    );
    let expected = reflected_xyz(&scene, r, l);
    for e in [Estimator::Fwd, Estimator::Hwss] {
        check_pixel(&scene, e, 4000, expected, "environment");
    }
}

#[test]
fn a_diffuse_point_under_a_rectangular_light_matches_the_form_factor() {
    // Radiance from a point under a parallel w × w rectangle at height h, centred above it:
    // L_o = r L F, with F = 4 F₁(a, a), a = w / 2h, the form factor to a rectangle with one corner
    // above the point: F₁ = (1/2π)(a/√(1+a²) atan(b/√(1+a²)) + b/√(1+b²) atan(a/√(1+b²))).
    let (r, l) = ([300.0, 600.0, 100.0], [500.0, 560.0, 60.0]);
    let (w, h) = (0.5f64, 1.0f64);
    let scene = scene_from(
        "rectangle",
        serde_json::json!({
            "camera": {"eye": [0, 0.5, 1], "target": [0, 0, 0], "fov_y_deg": 0.2, "width": 1, "height": 1},
            "max_depth": 1,
            "materials": {"m": {"reflectance": {"gaussians": [r]}}},
            "objects": [{"shape": {"quad": {"corner": [-5, 0, -5], "u": [0, 0, 10], "v": [10, 0, 0]}}, "material": "m"}],
            "lights": [{"shape": {"quad": {"corner": [-w / 2.0, h, -w / 2.0], "u": [w, 0, 0], "v": [0, 0, w]}},
                        "emission": {"gaussians": [l]}}]
        }),
    );
    let a = w / (2.0 * h);
    let s = (1.0 + a * a).sqrt();
    let f = 4.0 * (2.0 * a / s * (a / s).atan()) / std::f64::consts::TAU;
    let expected = reflected_xyz(&scene, r, l).map(|v| v * f);
    for e in [Estimator::Bwd, Estimator::BwdMc] {
        check_pixel(&scene, e, 4000, expected, "rectangle");
    }
}
