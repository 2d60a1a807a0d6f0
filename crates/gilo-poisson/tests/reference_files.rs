//! Reference files: the round trip, the shipped file of the older format, sharded runs whose
//! merged parts are bit-identical to one run, and the default z bins.

use gilo_core::io::{ReferenceSet, Shard, merge_references};
use gilo_image::Filter;
use gilo_poisson::domain::ZSpan;
use gilo_poisson::reference::{self, ReferenceSpec, WosProvenance, harmonic_measure_part};
use gilo_poisson::{Domain, ReferenceVolume, WosOptions};
use std::path::{Path, PathBuf};

fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("gilo-poisson-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn reference_files_round_trip() {
    let occ = Domain::builtin("occluder").unwrap();
    let opts = WosOptions::for_domain(&occ).with_footprint(Filter::Pixel);
    let r = reference::harmonic_measure_with(&occ, 9, 7, 8, 20, 3, &opts).unwrap();
    assert_eq!(r.z_spans, occ.z_spans());
    assert_eq!(r.z_spans.len(), 2);
    assert!(r.z_spans.iter().all(|s| s.closed));
    assert_eq!(r.domain.as_deref(), Some(occ.to_json().as_str()));
    let dir = temp_dir("ref");
    let path = dir.join("ref.safetensors");
    r.save(&path).unwrap();
    let back = ReferenceVolume::load(&path).unwrap();
    assert_eq!((&back, back.options.footprint), (&r, Filter::Pixel));
    std::fs::write(&path, b"not a file").unwrap();
    let msg = ReferenceVolume::load(&path).unwrap_err().to_string();
    assert!(msg.contains("ref.safetensors"), "{msg}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The header JSON of a safetensors file with `from` replaced by `to`.
fn edit_header(file: &[u8], from: &str, to: &str) -> Vec<u8> {
    let n = u64::from_le_bytes(file[..8].try_into().unwrap()) as usize;
    let header = std::str::from_utf8(&file[8..8 + n]).unwrap();
    let edited = header.replacen(from, to, 1);
    assert_ne!(edited, header);
    let mut out = (edited.len() as u64).to_le_bytes().to_vec();
    out.extend_from_slice(edited.as_bytes());
    out.extend_from_slice(&file[8 + n..]);
    out
}

/// `tests/data/legacy_occluder_v1.safetensors` was written by the `gilo-poisson-reference`
/// writer (`gilo poisson reference --domain occluder --res 9 --z-bins 8 --walks 20 --seed 3`).
/// It reads with the values of a run today, but in the bin that straddles the square's span end
/// (bin 6, since runs read only its own span's exits there), and files older still, with
/// `periodic` instead of `z_spans`, read as one span over [0, 1).
#[test]
fn files_of_the_older_format_still_read() {
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/legacy_occluder_v1.safetensors");
    let old = ReferenceVolume::load(&file).unwrap();
    let occ = Domain::builtin("occluder").unwrap();
    let opts = WosOptions::for_domain(&occ).with_footprint(Filter::Pixel);
    let now = reference::harmonic_measure_with(&occ, 9, 9, 8, 20, 3, &opts).unwrap();
    assert_eq!(old.domain, None);
    let bins = reference::SpanBins::new(&occ.z_spans(), 8).unwrap();
    let whole: Vec<usize> = (0..8).filter(|&b| bins.is_whole(b)).collect();
    assert_eq!(whole, [0, 1, 2, 3, 4, 5, 7]);
    let keep = |r: &ReferenceVolume| ReferenceVolume {
        slices: whole.iter().map(|&b| r.slices[b].clone()).collect(),
        domain: None,
        ..r.clone()
    };
    assert_eq!(keep(&old), keep(&now));
    assert_ne!(old.slices[6], now.slices[6], "the straddling bin reads its own span's exits only");
    let bytes = std::fs::read(&file).unwrap();
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header = std::str::from_utf8(&bytes[8..8 + n]).unwrap();
    let spans = &header[header.find("\\\"z_spans\\\"").unwrap()..header.find(",\\\"seed").unwrap()];
    let dir = temp_dir("legacy");
    let path = dir.join("old.safetensors");
    for (flag, closed) in [("true", true), ("false", false)] {
        std::fs::write(&path, edit_header(&bytes, spans, &format!("\\\"periodic\\\":{flag}"))).unwrap();
        let back = ReferenceVolume::load(&path).unwrap();
        assert_eq!(back.z_spans, [ZSpan { lo: 0.0, hi: 1.0, closed }]);
    }
    // Saved again, it is a file of the current format with the same contents.
    old.save(&path).unwrap();
    assert_eq!(ReferenceVolume::load(&path).unwrap(), old);
    std::fs::remove_dir_all(&dir).unwrap();
}

fn encode(set: &ReferenceSet<WosProvenance>) -> Vec<u8> {
    let mut out = Vec::new();
    set.write_to(&mut out).unwrap();
    out
}

/// Merging N = 1, 3 and 7 parts (a 13×11 star, pixel footprint) gives the bytes of one run, and
/// a part is not a reference until merged.
#[test]
fn merged_shards_are_bit_identical_to_one_run() {
    let star = Domain::builtin("star").unwrap();
    let options = WosOptions::for_domain(&star).with_footprint(Filter::Pixel);
    let spec = ReferenceSpec { width: 13, height: 11, z_bins: 8, walks: 30, seed: 5, options };
    let whole = reference::harmonic_measure_with(&star, 13, 11, 8, 30, 5, &options).unwrap();
    let expected = encode(&whole.to_set());
    for count in [1u32, 3, 7] {
        let parts: Vec<_> = (0..count)
            .rev()
            .map(|k| {
                let part = harmonic_measure_part(&star, &spec, Shard::new(k, count).unwrap()).unwrap();
                (PathBuf::from(format!("part{k}")), part)
            })
            .collect();
        let lone = ReferenceVolume::from_set(parts[0].1.clone()).unwrap_err().to_string();
        assert!(lone.contains("merge the parts"), "{lone}");
        assert_eq!(encode(&merge_references(parts).unwrap()), expected, "{count} parts");
    }
    // A part of another seed does not belong.
    let mut parts: Vec<_> = (0..3)
        .map(|k| (PathBuf::from(format!("part{k}")), harmonic_measure_part(&star, &spec, Shard::new(k, 3).unwrap())))
        .map(|(p, r)| (p, r.unwrap()))
        .collect();
    parts[1].1 = harmonic_measure_part(&star, &ReferenceSpec { seed: 6, ..spec }, Shard::new(1, 3).unwrap()).unwrap();
    let msg = merge_references(parts).unwrap_err().to_string();
    assert!(msg.contains("part1") && msg.contains("seed"), "{msg}");
}

#[test]
fn default_z_bins_follow_the_domains_thickness() {
    let bins = |name: &str, res: u32| reference::default_z_bins(&Domain::builtin(name).unwrap(), res, res).unwrap();
    // L²/A: the disk 4π, the occluder and open curve about 28: the floor of 128 bins.
    for name in ["disk", "square", "occluder", "open-curve"] {
        assert_eq!(bins(name, 96), 128, "{name}");
    }
    // The star's thin arms: L ≈ 11.5, A ≈ 0.77, L²/A ≈ 171 → 256 (also at 128² and 512²).
    assert_eq!(bins("star", 64), 256);
    assert_eq!(bins("star", 512), 256);
    // At most one bin per pixel of arc: 11.5 / (1.9/16) ≈ 97 → 128, the floor, at 16².
    assert_eq!(bins("star", 16), 128);
    // A thin annulus (radii 1 and 0.98): L²/A = (2π·1.98)² / (π·0.0396) ≈ 1244 → 2048, capped at
    // one bin per pixel of arc, 12.4 / (2/96) ≈ 597 → 1024; its area is the ring's.
    let ring = |r: f64, n: usize| gilo_poisson::Curve {
        points: (0..n)
            .map(|k| std::f64::consts::TAU * k as f64 / n as f64)
            .map(|t| [r * t.cos(), r * t.sin()])
            .collect(),
        closed: true,
    };
    let annulus = Domain::new(vec![ring(1.0, 512), ring(0.98, 512)]).unwrap();
    let exact = std::f64::consts::PI * (1.0 - 0.98f64 * 0.98);
    assert!((annulus.area() - exact).abs() < 2e-3 * exact, "annulus area {} against {exact}", annulus.area());
    assert_eq!(reference::default_z_bins(&annulus, 96, 96).unwrap(), 1024);
    // ... and at most 2^28 values: 1024² pixels leave 256 bins.
    assert_eq!(reference::default_z_bins(&annulus, 1024, 1024).unwrap(), 256);
    // Crossing curves count by the even–odd rule: two unit squares overlapping in a quarter leave
    // 2 · (1 − ¼) = 1.5 (the shoelace areas would say 2 or 0).
    let square = |x: f64, y: f64| gilo_poisson::Curve {
        points: vec![[x, y], [x + 1.0, y], [x + 1.0, y + 1.0], [x, y + 1.0]],
        closed: true,
    };
    let overlap = Domain::new(vec![square(0.0, 0.0), square(0.5, 0.5)]).unwrap();
    assert!((overlap.area() - 1.5).abs() < 1e-9, "{}", overlap.area());
}

#[test]
fn shipped_recipes_use_the_default_bins() {
    use gilo_poisson::kernel::{COMPLEX_RECIPE, DISK_RECIPE, OCTOPUS_RECIPE, OPEN_CURVE_RECIPE, STAR_RECIPE};
    let recipes = [
        ("disk", DISK_RECIPE),
        ("star", STAR_RECIPE),
        ("occluder", COMPLEX_RECIPE),
        ("open-curve", OPEN_CURVE_RECIPE),
        ("octopus", OCTOPUS_RECIPE),
    ];
    for (name, recipe) in recipes {
        let domain = Domain::builtin(name).unwrap();
        assert_eq!(reference::default_z_bins(&domain, recipe.res, recipe.res).unwrap(), recipe.z_bins, "{name}");
    }
}

/// A bin that straddles the end of a curve's span holds that curve's density only, over its part
/// of the bin. Exits drawn with density 0.8/0.33 on a span `[0, 0.33)` and 0.2/0.67 on
/// `[0.33, 1)`: bin 3 of 10 (`[0.3, 0.4)`, its centre on the second span, 0.7 of it there) must
/// read the second span's density. Blending the first span's sliver over the whole bin read
/// 0.867 (0.03 · 2.42 + 0.07 · 0.30, over 0.1), nearly three times the density.
#[test]
fn a_bin_across_two_spans_reads_its_own_spans_density() {
    use gilo_poisson::reference::SpanBins;
    let spans = [ZSpan { lo: 0.0, hi: 0.33, closed: true }, ZSpan { lo: 0.33, hi: 1.0, closed: true }];
    let bins = SpanBins::new(&spans, 10).unwrap();
    let mut rng = gilo_core::synthetic::Rng::new(3);
    let walks = 1_000_000u32;
    let mut counts = [0u32; 10];
    for _ in 0..walks {
        let z = if rng.uniform(0.0, 1.0) < 0.8 { rng.uniform(0.0, 0.33) } else { rng.uniform(0.33, 1.0) };
        if let Some(b) = bins.bin(z) {
            counts[b] += 1;
        }
    }
    let (first, second) = (0.8 / 0.33, 0.2 / 0.67);
    for (b, &count) in counts.iter().enumerate() {
        let expected = if b < 3 { first } else { second };
        let density = bins.density(b, count, walks);
        assert!((density / expected - 1.0).abs() < 0.02, "bin {b}: {density} for {expected}");
    }
    // The sliver [0.3, 0.33) of the first span is no bin's.
    assert_eq!(bins.bin(0.31), None);
    assert_eq!(bins.bin(0.35), Some(3));
}
