//! `gilo env convert` end to end: a shared map to octahedral and back keeps ∫L dω, and bad
//! input exits 2 naming the file, with no output written.

mod common;
use common::{assert_rejected, dir, gilo, json};
use gilo_image::Image;

const MAP: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data/envmaps/forest.exr");

#[test]
fn converts_both_ways_conserving_the_integral() {
    let d = dir("env");
    let oct = d.join("oct.exr");
    let row =
        json(&gilo(&["env", "convert", MAP, "--to", "octahedral", "--size", "128", "-o", &oct.display().to_string()]));
    assert_eq!(row["from"], "equirect");
    for r in row["integral_ratio"].as_array().unwrap() {
        assert!((r.as_f64().unwrap() - 1.0).abs() < 5e-3, "{row}");
    }
    let img = Image::read(&oct).unwrap();
    assert_eq!((img.width, img.height, img.channels), (128, 128, 3));
    // The square map is recognised as octahedral on the way back.
    let eq = d.join("eq.exr");
    let oct_s = oct.display().to_string();
    let row = json(&gilo(&[
        "env",
        "convert",
        &oct_s,
        "--to",
        "equirect",
        "--size",
        "64",
        "--env-rotate",
        "-30",
        "-o",
        &eq.display().to_string(),
    ]));
    assert_eq!(row["from"], "octahedral");
    assert_eq!(row["size"], serde_json::json!([128, 64]));
    for r in row["integral_ratio"].as_array().unwrap() {
        assert!((r.as_f64().unwrap() - 1.0).abs() < 5e-3, "{row}");
    }
}

#[test]
fn bad_input_is_rejected_naming_the_file() {
    let d = dir("env-bad");
    let out = d.join("out.exr");
    let nan = d.join("nan.exr");
    let mut img = Image::zeros(8, 4, 3);
    img.data[7] = f32::NAN;
    img.write(&nan).unwrap();
    let not_square = d.join("wide.exr");
    Image::zeros(8, 4, 3).write(&not_square).unwrap();
    let junk = d.join("junk.hdr");
    std::fs::write(&junk, b"#?RADIANCE\nnot really").unwrap();
    let (nan_s, wide_s, junk_s, out_s) = (
        nan.display().to_string(),
        not_square.display().to_string(),
        junk.display().to_string(),
        out.display().to_string(),
    );
    let missing = d.join("missing.exr").display().to_string();
    assert_rejected(
        &[
            (vec!["env", "convert", &missing, "--to", "octahedral", "--size", "8", "-o", &out_s], "missing.exr"),
            (vec!["env", "convert", &nan_s, "--to", "octahedral", "--size", "8", "-o", &out_s], "nan.exr"),
            (vec!["env", "convert", &junk_s, "--to", "octahedral", "--size", "8", "-o", &out_s], "junk.hdr"),
            (
                vec![
                    "env",
                    "convert",
                    &wide_s,
                    "--from",
                    "octahedral",
                    "--to",
                    "equirect",
                    "--size",
                    "8",
                    "-o",
                    &out_s,
                ],
                "wide.exr",
            ),
            (vec!["env", "convert", &wide_s, "--to", "octahedral", "--size", "0", "-o", &out_s], "size"),
        ],
        &out,
        &d,
    );
}
