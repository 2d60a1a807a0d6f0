//! Image files: EXR round trips for C = 1..=4, PNG previews, PNG input, PNG masks (grey 8/16 bit
//! and indexed), atomic writes, errors that name the file, and the shared environment maps.

use gilo_raster::image::read_mask_png;
use gilo_raster::{Image, MaskImage};
use std::path::{Path, PathBuf};

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("gilo-raster-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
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
    let dir = Path::new("/work/shared/data/envmaps");
    let Ok(entries) = std::fs::read_dir(dir) else {
        eprintln!("skipping: {} not present", dir.display());
        return;
    };
    let mut n = 0;
    for e in entries.filter_map(|e| e.ok()) {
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
