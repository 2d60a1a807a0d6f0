//! `gilo poisson reference --shard K/N` and `gilo reference merge` end to end: merged parts are
//! the bytes of one run, and bad shard sets exit 2, name the file and write nothing.

use gilo_core::io::{ReferenceSet, Shard, SliceLayout};
use std::collections::BTreeMap;
use std::path::Path;

mod common;
use common::{assert_rejected, dir, gilo, json};

/// The grid and seed of the small run.
const RUN: &str = "--res 16 --seed 4";

/// `gilo poisson reference` on the star with 8 bins and 40 walks, `extra` options, to `out`.
fn reference(extra: &str, out: &Path) -> serde_json::Value {
    let fixed = "poisson reference --domain star --z-bins 8 --walks 40";
    let args: Vec<String> = fixed
        .split_whitespace()
        .chain(extra.split_whitespace())
        .map(String::from)
        .chain(["-o".into(), p(out)])
        .collect();
    json(&gilo(&args.iter().map(String::as_str).collect::<Vec<_>>()))
}

fn p(path: &Path) -> String {
    path.display().to_string()
}

/// Writes parts `0..count` of the small star run (with `extra` options) into `d`.
fn parts(d: &Path, tag: &str, extra: &str, count: u32) -> Vec<String> {
    (0..count)
        .map(|k| {
            let part = d.join(format!("{tag}{k}of{count}.safetensors"));
            let summary = reference(&format!("{extra} --shard {k}/{count}"), &part);
            assert_eq!(summary["shard"], format!("{k}/{count}"));
            p(&part)
        })
        .collect()
}

#[test]
fn merged_shards_are_the_bytes_of_one_run() {
    let d = dir("ref-merge");
    let whole = d.join("whole.safetensors");
    reference(RUN, &whole);
    let expected = std::fs::read(&whole).unwrap();
    for count in [1u32, 3, 7] {
        let mut files = parts(&d, "p", RUN, count);
        files.reverse();
        let merged = d.join(format!("merged{count}.safetensors"));
        let out = p(&merged);
        let args: Vec<&str> =
            ["reference", "merge"].into_iter().chain(files.iter().map(String::as_str)).chain(["-o", &out]).collect();
        let summary = json(&gilo(&args));
        assert_eq!((summary["kind"].as_str(), summary["parts"].as_u64()), (Some("poisson-wos"), Some(count.into())));
        assert!(std::fs::read(&merged).unwrap() == expected, "{count} parts differ from one run");
    }
    // The merged file is a reference like any other.
    let kernel = p(&d.join("k.json"));
    let args = ["poisson", "fit", "--domain", "star", "--gaussians", "6", "--iters", "5", "--reference"];
    json(&gilo(&[&args[..], &[&p(&d.join("merged3.safetensors")), "-o", &kernel]].concat()));
}

#[test]
fn bad_shard_sets_exit_2_name_the_file_and_write_nothing() {
    let d = dir("ref-bad");
    let good = parts(&d, "p", RUN, 3);
    let other_seed = parts(&d, "seed", "--res 16 --seed 5", 3).remove(1);
    let other_grid = parts(&d, "grid", "--res 12 --seed 4", 3).remove(1);
    let other_domain = {
        let part = d.join("disk1of3.safetensors");
        let fixed = "poisson reference --domain disk --res 16 --z-bins 8 --walks 40 --seed 4 --shard 1/3 -o";
        json(&gilo(&fixed.split_whitespace().chain([p(&part).as_str()]).collect::<Vec<_>>()));
        p(&part)
    };
    let other_count = parts(&d, "half", RUN, 2).remove(1);
    let other_kind = {
        let part = d.join("prt1of3.safetensors");
        let layout = SliceLayout { slices: 8, height: 16, width: 16, channels: 1 };
        let shard = Shard::new(1, 3).unwrap();
        let set = ReferenceSet {
            kind: "prt-transport".into(),
            layout,
            shard: Some(shard),
            values: vec![0.5; 8 * shard.len(256)],
            mask: None,
            counts: BTreeMap::new(),
            provenance: serde_json::json!({"scene": "box"}),
        };
        set.write(&part).unwrap();
        p(&part)
    };
    let bytes = std::fs::read(&good[2]).unwrap();
    let truncated = p(&d.join("truncated.safetensors"));
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();
    let corrupt = p(&d.join("corrupt.safetensors"));
    let mut flipped = bytes.clone();
    flipped[12] ^= 0x20;
    std::fs::write(&corrupt, flipped).unwrap();
    let whole = d.join("whole.safetensors");
    reference(RUN, &whole);
    let whole = p(&whole);
    let missing = p(&d.join("missing.safetensors"));

    let out = d.join("merged.safetensors");
    let o = p(&out);
    let merge = |files: &[&str]| -> Vec<String> {
        ["reference", "merge"].iter().chain(files).chain(&["-o", &o]).map(|s| s.to_string()).collect()
    };
    let (g0, g1, g2) = (good[0].as_str(), good[1].as_str(), good[2].as_str());
    let cases: Vec<(Vec<String>, String)> = vec![
        (merge(&[g0, g1]), format!("part 2/3 is missing from the shard set {g0}, {g1}")),
        (merge(&[g0, g1, g1, g2]), format!("{g1}: repeats part 1/3")),
        (
            merge(&[g0, &other_seed, g2]),
            format!("{other_seed}: does not belong with {g0}: provenance differs at \"seed\""),
        ),
        (merge(&[g0, &other_grid, g2]), format!("{other_grid}: does not belong with {g0}: layout")),
        (merge(&[g0, &other_domain, g2]), format!("{other_domain}: does not belong with {g0}: provenance differs")),
        (merge(&[g0, g1, &other_count]), format!("{other_count}: does not belong with {g0}: part 1/2")),
        (merge(&[g0, &other_kind, g2]), format!("{other_kind}: does not belong with {g0}: kind \"prt-transport\"")),
        (merge(&[g0, g1, &truncated]), format!("{truncated}: invalid safetensors")),
        (merge(&[g0, g1, &corrupt]), corrupt.clone()),
        (merge(&[g0, g1, &whole]), format!("{whole}: this is a complete reference")),
        (merge(&[g0, g1, &missing]), missing.clone()),
        (merge(&[g0, g1, &truncated]), truncated.clone()),
        (
            "poisson reference --domain star --res 16 --shard 3/3 -o"
                .split(' ')
                .map(String::from)
                .chain([o.clone()])
                .collect(),
            "3/3".into(),
        ),
    ];
    let cases: Vec<(Vec<&str>, &str)> =
        cases.iter().map(|(a, n)| (a.iter().map(String::as_str).collect(), n.as_str())).collect();
    assert_rejected(&cases, &out, &d);
    // A part is no reference for a fit until merged.
    let kernel = d.join("k.json");
    let fit = ["poisson", "fit", "--domain", "star", "--gaussians", "4", "--reference", g1, "-o", &p(&kernel)];
    assert_rejected(&[(fit.to_vec(), &format!("{g1}: this is part 1/3 of a sharded reference")[..])], &kernel, &d);
}
