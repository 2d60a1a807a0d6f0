//! Merging the parts of a sharded reference into the complete one.
//!
//! The parts must form one run: the same kind, layout, part count, mask, count names and
//! provenance, and each part `0..N` exactly once. Each unit's values are copied from the part
//! that owns it and the counts are summed, so the result is bit-identical to an unsharded run.

use super::{ReferenceSet, Shard};
use crate::error::{GiloError, Result};
use serde::Serialize;
use serde::de::DeserializeOwned;
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn bad(msg: impl Into<String>) -> GiloError {
    GiloError::Format(msg.into())
}

/// The part a reference holds, or an error if it is complete.
fn shard_of<P>(part: &ReferenceSet<P>) -> Result<Shard> {
    part.shard.ok_or_else(|| bad("this is a complete reference, not a part of a sharded run"))
}

/// The first place where two JSON values differ, as a path like `options.epsilon`.
fn difference(a: &Value, b: &Value) -> Option<String> {
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let keys = x.keys().chain(y.keys().filter(|k| !x.contains_key(*k)));
            keys.into_iter().find_map(|k| match (x.get(k), y.get(k)) {
                (Some(u), Some(v)) => {
                    difference(u, v).map(|d| if d.is_empty() { k.clone() } else { format!("{k}.{d}") })
                }
                _ => Some(k.clone()),
            })
        }
        _ => (a != b).then(String::new),
    }
}

/// Why `part` cannot join the run of `first`, if it cannot.
fn mismatch<P: Serialize + PartialEq>(first: &ReferenceSet<P>, part: &ReferenceSet<P>) -> Result<Option<String>> {
    let (a, b) = (shard_of(first)?, shard_of(part)?);
    let what = if part.kind != first.kind {
        format!("kind \"{}\" against \"{}\"", part.kind, first.kind)
    } else if part.layout != first.layout {
        format!("layout {:?} against {:?}", part.layout, first.layout)
    } else if b.count() != a.count() {
        format!("part {b} of a {}-part run, against {a}", b.count())
    } else if part.mask.is_some() != first.mask.is_some() {
        "a mask where the other has none (or the reverse)".into()
    } else if !part.counts.keys().eq(first.counts.keys()) {
        "different count names".into()
    } else if part.provenance != first.provenance {
        let json = |p: &P| serde_json::to_value(p).unwrap_or(Value::Null);
        let field = difference(&json(&part.provenance), &json(&first.provenance)).unwrap_or_default();
        format!("provenance differs at \"{field}\"")
    } else {
        return Ok(None);
    };
    Ok(Some(what))
}

/// Checks that `parts` are the parts `0..N` of one run, each once; errors name the file.
fn check_set<P: Serialize + PartialEq>(parts: &[(PathBuf, ReferenceSet<P>)]) -> Result<()> {
    let (first_path, first) = parts.first().ok_or_else(|| GiloError::InvalidArgument("no parts to merge".into()))?;
    let count = shard_of(first).map_err(|e| e.in_file(first_path))?.count();
    let mut seen: BTreeMap<u32, &Path> = BTreeMap::new();
    for (path, part) in parts {
        if let Some(why) = mismatch(first, part).map_err(|e| e.in_file(path))? {
            return Err(bad(format!("does not belong with {}: {why}", first_path.display())).in_file(path));
        }
        let shard = shard_of(part)?;
        if let Some(other) = seen.insert(shard.index(), path) {
            return Err(bad(format!("repeats part {shard}, already in {}", other.display())).in_file(path));
        }
    }
    if let Some(missing) = (0..count).zip(seen.keys().copied().chain(std::iter::once(count))).find(|(k, s)| k != s) {
        let files: Vec<String> = parts.iter().map(|(p, _)| p.display().to_string()).collect();
        return Err(GiloError::InvalidArgument(format!(
            "part {}/{count} is missing from the shard set {}",
            missing.0,
            files.join(", ")
        )));
    }
    Ok(())
}

/// Merges the parts of one sharded run (each with the file it came from, for errors) into the
/// complete reference.
///
/// The parts must form one run: the same kind, layout, part count, mask, count names and
/// provenance, and each part `0..N` exactly once. Each unit's values are copied from the part
/// that owns it and the counts are summed, so the result is bit-identical to an unsharded run.
pub fn merge_references<P: Serialize + DeserializeOwned + PartialEq>(
    parts: Vec<(PathBuf, ReferenceSet<P>)>,
) -> Result<ReferenceSet<P>> {
    check_set(&parts)?;
    let first = &parts[0].1;
    let units = first.layout.units()?;
    let (slices, c) = (first.layout.slices, first.layout.channels);
    let mut values = vec![0.0; slices * units * c];
    let mut mask = first.mask.as_ref().map(|_| vec![0.0; units]);
    let mut counts: BTreeMap<String, u64> = first.counts.keys().map(|k| (k.clone(), 0)).collect();
    for (path, part) in &parts {
        let shard = shard_of(part)?;
        let n = part.part_units()?;
        for (t, u) in shard.units(units).enumerate() {
            for s in 0..slices {
                values[(s * units + u) * c..][..c].copy_from_slice(&part.values[(s * n + t) * c..][..c]);
            }
            if let (Some(m), Some(p)) = (mask.as_mut(), part.mask.as_ref()) {
                m[u] = p[t];
            }
        }
        for (name, total) in counts.iter_mut() {
            *total = total
                .checked_add(part.counts[name])
                .ok_or_else(|| bad(format!("count \"{name}\" overflows")).in_file(path))?;
        }
    }
    let (_, first) = parts.into_iter().next().ok_or_else(|| GiloError::InvalidArgument("no parts to merge".into()))?;
    Ok(ReferenceSet { shard: None, values, mask, counts, ..first })
}

/// Reads the parts `inputs` of any kind, merges them and writes the complete reference to
/// `output` atomically (nothing is written if any part is bad); errors name the file. Returns
/// the merged reference.
pub fn merge_reference_files(inputs: &[PathBuf], output: &Path) -> Result<ReferenceSet<Value>> {
    let parts = inputs
        .iter()
        .map(|path| ReferenceSet::<Value>::read(path).map(|set| (path.clone(), set)))
        .collect::<Result<Vec<_>>>()?;
    let merged = merge_references(parts)?;
    merged.write(output)?;
    Ok(merged)
}
