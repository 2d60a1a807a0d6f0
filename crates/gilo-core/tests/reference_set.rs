//! The reference container: round trips, merging shards bit for bit, bad shard sets, and
//! mutated files that must fail cleanly (never panic, never allocate beyond the file).

use gilo_core::io::{ReferenceSet, Shard, SliceLayout, merge_references};
use gilo_core::synthetic::Rng;
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::path::PathBuf;

const LAYOUT: SliceLayout = SliceLayout { slices: 3, height: 5, width: 7, channels: 2 };

/// The value of unit `u`, slice `s`, channel `c` of the test run (any function of those alone).
fn value(s: usize, u: usize, c: usize) -> f32 {
    (s * 1000 + u * 10 + c) as f32 * 0.125 - 3.0
}

/// Part `shard` of the test run, computed unit by unit as a sharded precompute would.
fn part(shard: Option<Shard>, seed: u64) -> ReferenceSet<Value> {
    let units = LAYOUT.height * LAYOUT.width;
    let mine: Vec<usize> = shard.unwrap_or(Shard::WHOLE).units(units).collect();
    let mut values = Vec::new();
    for s in 0..LAYOUT.slices {
        values.extend(mine.iter().flat_map(|&u| (0..LAYOUT.channels).map(move |c| value(s, u, c))));
    }
    ReferenceSet {
        kind: "test-transport".into(),
        layout: LAYOUT,
        shard,
        values,
        mask: Some(mine.iter().map(|&u| (u % 3 != 0) as u8 as f32).collect()),
        counts: BTreeMap::from([("rays".to_string(), 5 * mine.len() as u64), ("units".to_string(), mine.len() as u64)]),
        provenance: json!({"scene": "box", "seed": seed, "sampler": {"spp": 16, "jitter": 0.5}}),
    }
}

fn bytes(set: &ReferenceSet<Value>) -> Vec<u8> {
    let mut out = Vec::new();
    set.write_to(&mut out).unwrap();
    out
}

fn parts(count: u32, seed: u64) -> Vec<(PathBuf, ReferenceSet<Value>)> {
    (0..count).map(|k| (format!("part{k}").into(), part(Some(Shard::new(k, count).unwrap()), seed))).collect()
}

#[test]
fn files_round_trip_and_shards_merge_bit_for_bit() {
    let whole = part(None, 1);
    assert_eq!(ReferenceSet::<Value>::parse(&bytes(&whole)).unwrap(), whole);
    for count in [1u32, 3, 7] {
        let mut set = parts(count, 1);
        // Parts may come in any order; each also round-trips through its own file.
        set.reverse();
        for (_, p) in &set {
            assert_eq!(&ReferenceSet::<Value>::parse(&bytes(p)).unwrap(), p);
        }
        let merged = merge_references(set).unwrap();
        assert_eq!(bytes(&merged), bytes(&whole), "{count} parts");
    }
}

fn merge_error(set: Vec<(PathBuf, ReferenceSet<Value>)>) -> String {
    merge_references(set).unwrap_err().to_string()
}

#[test]
fn bad_shard_sets_name_the_part() {
    let mut missing = parts(3, 1);
    missing.remove(1);
    assert!(merge_error(missing).contains("part 1/3 is missing"));
    let mut repeated = parts(3, 1);
    repeated.push(("again".into(), repeated[2].1.clone()));
    assert!(merge_error(repeated).contains("again: repeats part 2/3, already in part2"));
    let mut other_seed = parts(3, 1);
    other_seed[2].1 = parts(3, 2).remove(2).1;
    assert!(merge_error(other_seed).contains("part2: does not belong with part0: provenance differs at \"seed\""));
    let mut other_count = parts(3, 1);
    other_count[1].1 = parts(4, 1).remove(1).1;
    assert!(merge_error(other_count).contains("part1:"));
    let mut other_kind = parts(3, 1);
    other_kind[1].1.kind = "poisson-wos".into();
    assert!(merge_error(other_kind).contains("kind"));
    let mut complete = parts(1, 1);
    complete[0].1.shard = None;
    assert!(merge_error(complete).contains("part0: this is a complete reference"));
}

/// A file whose header JSON has `from` replaced by `to` (the header length updated).
fn edit_header(file: &[u8], from: &str, to: &str) -> Vec<u8> {
    let n = u64::from_le_bytes(file[..8].try_into().unwrap()) as usize;
    let header = std::str::from_utf8(&file[8..8 + n]).unwrap();
    assert!(header.contains(from), "{header}");
    let edited = header.replacen(from, to, 1);
    let mut out = (edited.len() as u64).to_le_bytes().to_vec();
    out.extend_from_slice(edited.as_bytes());
    out.extend_from_slice(&file[8 + n..]);
    out
}

#[test]
fn declared_sizes_must_match_the_bytes() {
    let file = bytes(&part(None, 1));
    for (from, to) in [
        (r#"\"height\":5"#, r#"\"height\":500000000000"#),
        (r#"\"height\":5"#, r#"\"height\":18446744073709551615"#),
        (r#"\"slices\":3"#, r#"\"slices\":0"#),
        (r#""version":"1""#, r#""version":"9""#),
        (r#""shape":[3,5,7,2]"#, r#""shape":[3,7,5,2]"#),
    ] {
        let err = ReferenceSet::<Value>::parse(&edit_header(&file, from, to)).unwrap_err();
        eprintln!("{to}: {err}");
        assert!(!err.to_string().is_empty());
    }
    let part = bytes(&part(Some(Shard::new(1, 3).unwrap()), 1));
    assert!(ReferenceSet::<Value>::parse(&edit_header(&part, r#""1/3""#, r#""3/3""#)).is_err());
    // Part 2/3 owns 11 of the 35 units, not 12.
    assert!(ReferenceSet::<Value>::parse(&edit_header(&part, r#""1/3""#, r#""2/3""#)).is_err());
}

/// Truncations, bit flips and byte insertions of a real file: each parses or fails, cleanly.
#[test]
fn mutated_files_fail_cleanly() {
    let file = bytes(&part(Some(Shard::new(2, 7).unwrap()), 1));
    let seed = 0x5EED_0001;
    eprintln!("mutation seed {seed:#x}, {} bytes", file.len());
    let mut rng = Rng::new(seed);
    let (mut ok, mut failed) = (0, 0);
    for round in 0..3000 {
        let mut m = file.clone();
        match round % 3 {
            0 => m.truncate(rng.below(m.len())),
            1 => {
                let at = rng.below(m.len());
                m[at] ^= 1 << rng.below(8);
            }
            _ => m.insert(rng.below(m.len() + 1), rng.below(256) as u8),
        }
        match ReferenceSet::<Value>::parse(&m) {
            Ok(set) => {
                assert!(set.values.len() * 4 <= m.len());
                ok += 1;
            }
            Err(_) => failed += 1,
        }
    }
    eprintln!("{ok} mutated files parsed, {failed} failed cleanly");
    assert!(failed > 0);
}
