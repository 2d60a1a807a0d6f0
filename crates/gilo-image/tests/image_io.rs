//! Image files: EXR round trips for C = 1..=4, PNG previews, PNG input, PNG masks (grey 8/16 bit
//! and indexed), Radiance HDR input, atomic writes, errors that name the file, and the shared
//! environment maps.

use gilo_image::read_mask_png;
use gilo_image::{Image, MaskImage};
use std::path::{Path, PathBuf};

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("gilo-image-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn shared_envmaps() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/envmaps")
}

fn ramp(w: u32, h: u32, c: usize) -> Image {
    let data = (0..(w * h) as usize * c).map(|i| (i as f32 * 0.37).sin() * 3.0 + 0.5).collect();
    Image::from_data(w, h, c, data).unwrap()
}

#[test]
fn exr_round_trip_all_channel_counts() {
    let d = dir("exr");
    for c in 1..=4 {
        let img = ramp(13, 7, c);
        let p = d.join(format!("c{c}.exr"));
        img.write(&p).unwrap();
        let back = Image::read(&p).unwrap();
        assert_eq!(back, img, "C={c}");
    }
    // No temporary files are left behind.
    let left: Vec<_> = std::fs::read_dir(&d)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with('.'))
        .collect();
    assert!(left.is_empty());
}

#[test]
fn png_previews_and_input() {
    let d = dir("png");
    for c in 1..=4 {
        let img = ramp(20, 10, c);
        let p = d.join(format!("c{c}.png"));
        img.write(&p).unwrap();
        let back = Image::read(&p).unwrap();
        assert_eq!((back.width, back.height), (20, 10));
        assert_eq!(back.channels, if c == 4 { 4 } else { 3 });
        assert!(back.data.iter().all(|v| (0.0..=1.0).contains(v)));
    }
    // A grey PNG reads as one linear channel: sRGB 188 ≈ 0.5 linear.
    let p = d.join("grey.png");
    write_png(&p, 2, 1, png::ColorType::Grayscale, png::BitDepth::Eight, &[0, 188], None);
    let g = Image::read(&p).unwrap();
    assert_eq!(g.channels, 1);
    assert!(g.data[0] == 0.0 && (g.data[1] - 0.5).abs() < 0.01);
}

fn write_png(p: &Path, w: u32, h: u32, ct: png::ColorType, bd: png::BitDepth, data: &[u8], palette: Option<Vec<u8>>) {
    let f = std::fs::File::create(p).unwrap();
    let mut e = png::Encoder::new(std::io::BufWriter::new(f), w, h);
    e.set_color(ct);
    e.set_depth(bd);
    if let Some(pal) = palette {
        e.set_palette(pal);
    }
    let mut wr = e.write_header().unwrap();
    wr.write_image_data(data).unwrap();
    wr.finish().unwrap();
}

#[test]
fn masks_from_grey_and_indexed_png() {
    let d = dir("mask");
    let p8 = d.join("m8.png");
    write_png(&p8, 3, 2, png::ColorType::Grayscale, png::BitDepth::Eight, &[0, 1, 2, 3, 4, 255], None);
    assert_eq!(read_mask_png(&p8).unwrap(), MaskImage { width: 3, height: 2, ids: vec![0, 1, 2, 3, 4, 255] });
    let p16 = d.join("m16.png");
    write_png(&p16, 2, 1, png::ColorType::Grayscale, png::BitDepth::Sixteen, &[0x01, 0x02, 0xff, 0xff], None);
    assert_eq!(read_mask_png(&p16).unwrap().ids, vec![0x0102, 0xffff]);
    let pi = d.join("mi.png");
    // 4-bit indexed: two pixels per byte.
    write_png(&pi, 4, 1, png::ColorType::Indexed, png::BitDepth::Four, &[0x12, 0x3f], Some(vec![0; 16 * 3]));
    assert_eq!(read_mask_png(&pi).unwrap().ids, vec![1, 2, 3, 15]);
    let prgb = d.join("rgb.png");
    write_png(&prgb, 1, 1, png::ColorType::Rgb, png::BitDepth::Eight, &[1, 2, 3], None);
    let e = read_mask_png(&prgb).unwrap_err().to_string();
    assert!(e.contains("rgb.png") && e.contains("greyscale"), "{e}");
}

#[test]
fn errors_name_the_file() {
    let d = dir("err");
    let missing = d.join("missing.exr");
    let e = Image::read(&missing).unwrap_err().to_string();
    assert!(e.contains("missing.exr"), "{e}");
    let junk = d.join("junk.png");
    std::fs::write(&junk, b"not a png").unwrap();
    let e = Image::read(&junk).unwrap_err().to_string();
    assert!(e.contains("junk.png"), "{e}");
    let e = ramp(2, 2, 1).write(&d.join("no_dir").join("x.exr")).unwrap_err().to_string();
    assert!(e.contains("x.exr"), "{e}");
    assert!(ramp(2, 2, 1).write(&d.join("x.tiff")).is_err());
}

#[test]
fn reads_shared_environment_maps() {
    let dir = shared_envmaps();
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap().filter_map(|e| e.ok()) {
        let p = e.path();
        if p.extension().is_some_and(|x| x == "exr") {
            let img = Image::read(&p).unwrap();
            eprintln!("{}: {}x{}x{}, max {:.3}", p.display(), img.width, img.height, img.channels, img.max_abs());
            assert_eq!(img.channels, 3);
            assert!(img.data.iter().all(|v| v.is_finite()));
            n += 1;
        }
    }
    assert!(n > 0);
}

/// A flat (not run-length encoded) Radiance file written byte by byte, independently of any
/// encoder: RGBE `(m_r, m_g, m_b, e)` is `m · 2^(e − 136)`.
fn flat_rgbe(width: u32, height: u32, pixels: &[[u8; 4]]) -> Vec<u8> {
    let mut bytes = format!("#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y {height} +X {width}\n").into_bytes();
    for p in pixels {
        bytes.extend_from_slice(p);
    }
    bytes
}

#[test]
fn radiance_hdr_reads_flat_rgbe_exactly() {
    let d = dir("hdr");
    let pixels =
        [[128, 64, 32, 129], [255, 1, 0, 140], [0, 0, 0, 0], [200, 100, 50, 100], [1, 2, 3, 128], [9, 9, 9, 136]];
    let p = d.join("flat.hdr");
    std::fs::write(&p, flat_rgbe(3, 2, &pixels)).unwrap();
    let img = Image::read(&p).unwrap();
    assert_eq!((img.width, img.height, img.channels), (3, 2, 3));
    for (k, px) in pixels.iter().enumerate() {
        for c in 0..3 {
            let expected = if px[3] == 0 { 0.0 } else { px[c] as f64 * 2f64.powi(px[3] as i32 - 136) };
            let got = img.data[k * 3 + c] as f64;
            // The decoder may centre the mantissa bin (m + ½): allow half a step.
            let step = if px[3] == 0 { 0.0 } else { 2f64.powi(px[3] as i32 - 136) };
            assert!(
                (got - expected).abs() <= 0.5 * step + 1e-12 * expected,
                "pixel {k} channel {c}: {got} vs {expected}"
            );
        }
    }
}

#[test]
fn radiance_hdr_matches_the_exr_it_was_encoded_from() {
    // A shared map, downsampled, encoded to run-length RGBE by the `image` crate's encoder,
    // read back: RGBE keeps 8 mantissa bits, so each sample is within 1/128 of its channel max.
    let src = Image::read(&shared_envmaps().join("studio.exr")).unwrap();
    let (w, h) = (64u32, 32u32);
    let mut rgb = Vec::with_capacity((w * h * 3) as usize);
    for y in 0..h {
        for x in 0..w {
            for c in 0..3 {
                rgb.push(src.get(x * src.width / w, y * src.height / h, c));
            }
        }
    }
    let pixels: Vec<image::Rgb<f32>> = rgb.chunks_exact(3).map(|p| image::Rgb([p[0], p[1], p[2]])).collect();
    let mut bytes = Vec::new();
    image::codecs::hdr::HdrEncoder::new(&mut bytes).encode(&pixels, w as usize, h as usize).unwrap();
    let p = dir("hdr-rle").join("studio.hdr");
    std::fs::write(&p, &bytes).unwrap();
    let back = Image::read(&p).unwrap();
    assert_eq!((back.width, back.height, back.channels), (w, h, 3));
    for (k, (a, b)) in back.data.iter().zip(&rgb).enumerate() {
        let px = &rgb[k / 3 * 3..k / 3 * 3 + 3];
        let scale = px.iter().fold(0f32, |m, v| m.max(v.abs()));
        assert!((a - b).abs() <= scale / 128.0 + 1e-30, "sample {k}: {a} vs {b}");
    }
}

#[test]
fn radiance_hdr_bad_input_names_the_file() {
    let d = dir("hdr-bad");
    // A header within MAX_SIDE that declares 4.6M pixels in a 3 kB file (a truncated map): refused
    // before its 55 MB of pixels are allocated.
    let mut short = b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 2300 +X 2000\n".to_vec();
    short.extend(std::iter::repeat_n(7u8, 2800));
    let cases: [(&str, Vec<u8>, &str); 4] = [
        ("garbage.hdr", b"P6 not radiance".to_vec(), ""),
        ("truncated.hdr", flat_rgbe(4, 4, &[[1, 2, 3, 130]; 5]), ""),
        ("huge.hdr", b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 1000000 +X 1000000\n".to_vec(), "outside"),
        ("short.hdr", short, "per byte"),
    ];
    for (name, bytes, why) in cases {
        let p = d.join(name);
        std::fs::write(&p, bytes).unwrap();
        let e = Image::read(&p).unwrap_err().to_string();
        assert!(e.contains(name) && e.contains(why), "{name}: {e}");
    }
}
