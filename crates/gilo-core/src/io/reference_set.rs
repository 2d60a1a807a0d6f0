//! The reference container: the slices of a precomputed reference (f32 values on a grid of work
//! units, e.g. the z bins of a Poisson kernel or the directions of a lightmap transport), an
//! optional mask, the shard it holds, additive run counts and a typed provenance.
//!
//! The file format is documented on [`ReferenceSet`].

use super::safetensors as st;
use super::{AtomicFile, Shard};
use crate::error::{GiloError, Result};
use safetensors::Dtype;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;

/// The `__metadata__.format` tag of reference files.
pub const REFERENCE_TAG: &str = "gilo-reference-set";

const VERSION: &str = "1";

fn bad(msg: impl Into<String>) -> GiloError {
    GiloError::Format(msg.into())
}

/// The shape of a complete reference: `slices` slices of a `height × width` grid of work units
/// with `channels` values each.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SliceLayout {
    /// Slices S (z bins, directions, …).
    pub slices: usize,
    /// Rows H of the unit grid.
    pub height: usize,
    /// Columns W of the unit grid.
    pub width: usize,
    /// Values per unit and slice C.
    pub channels: usize,
}

impl SliceLayout {
    /// The number of work units `H·W`, checking every size ≥ 1 and that the values of a complete
    /// reference can be counted (no overflow).
    pub fn units(&self) -> Result<usize> {
        let n = [self.height, self.width, self.slices, self.channels]
            .iter()
            .try_fold(1usize, |n, &d| if d == 0 { None } else { n.checked_mul(d) });
        n.map(|_| self.height * self.width).ok_or_else(|| bad(format!("bad layout {self:?}")))
    }
}

/// A reference, complete or one part of a sharded run, with provenance of type `P`.
///
/// # File format (an interface)
/// One safetensors file, written atomically, with
/// - tensor `slices`, F32 little-endian: `[S, H, W, C]` in a complete file (value `c` of unit
///   `(j, i)` in slice `s` at `[s][j][i][c]`), `[S, n, C]` in part `K/N`, whose `n` units are
///   those of [`Shard::units`] over the flat index `u = j·W + i`, in order;
/// - tensor `mask` (optional), F32: `[H, W]` in a complete file, `[n]` in a part;
/// - `__metadata__`: `format = "gilo-reference-set"`, `version = "1"`, `kind` (who made it and
///   how to read the provenance, e.g. `poisson-wos`), `layout` (JSON `{"slices", "height",
///   "width", "channels"}`), `shard` (`"K/N"`, in parts only), `counts` (a JSON object of
///   integers that add up over parts) and `provenance` (the JSON of the kind's provenance type).
///
/// Nothing in the file depends on the time or the machine, so merging the parts of a sharded run
/// ([`merge_references`](super::merge_references)) writes the same bytes as one unsharded run.
#[derive(Debug, Clone, PartialEq)]
pub struct ReferenceSet<P> {
    /// What made it and how to read `provenance` (e.g. `poisson-wos`).
    pub kind: String,
    /// The shape of the complete reference.
    pub layout: SliceLayout,
    /// `None` for a complete reference, else the part it holds.
    pub shard: Option<Shard>,
    /// The values of this part's units, `[slice][unit][channel]` (units in the order of
    /// [`Shard::units`]).
    pub values: Vec<f32>,
    /// One flag per unit of this part (1 inside, 0 outside), if the kind has a mask.
    pub mask: Option<Vec<f32>>,
    /// Run counts (walks, rays, …) that add up over parts.
    pub counts: BTreeMap<String, u64>,
    /// Everything that determines the values: parts of one run have equal provenance.
    pub provenance: P,
}

impl<P: Serialize + DeserializeOwned> ReferenceSet<P> {
    /// The number of units this part holds.
    pub fn part_units(&self) -> Result<usize> {
        let units = self.layout.units()?;
        Ok(self.shard.map_or(units, |s| s.len(units)))
    }

    /// Checks the lengths of `values` and `mask` against the layout and the shard, and that every
    /// value is finite.
    pub fn check(&self) -> Result<()> {
        let n = self.part_units()?;
        if self.kind.is_empty() {
            return Err(bad("a reference needs a kind"));
        }
        if self.values.len() != self.layout.slices * n * self.layout.channels {
            return Err(bad(format!("{} values for {n} units of layout {:?}", self.values.len(), self.layout)));
        }
        if self.mask.as_ref().is_some_and(|m| m.len() != n) {
            return Err(bad(format!("a mask of {n} units expected")));
        }
        if self.values.iter().chain(self.mask.iter().flatten()).any(|v| !v.is_finite()) {
            return Err(GiloError::NonFinite("a reference value".into()));
        }
        Ok(())
    }

    /// The tensor shapes of the file: `slices`, then `mask`.
    fn shapes(&self) -> Result<(Vec<usize>, Vec<usize>)> {
        let SliceLayout { slices, height, width, channels } = self.layout;
        Ok(match self.shard {
            None => (vec![slices, height, width, channels], vec![height, width]),
            Some(_) => {
                let n = self.part_units()?;
                (vec![slices, n, channels], vec![n])
            }
        })
    }

    /// Writes the file (see [`ReferenceSet`]) to `out`.
    pub fn write_to(&self, out: &mut impl Write) -> Result<()> {
        self.check()?;
        let (values, mask) = self.shapes()?;
        let mut header = st::Header::new(REFERENCE_TAG);
        header.text("version", VERSION.into());
        header.text("kind", self.kind.clone());
        header.text("layout", to_json(&self.layout)?);
        if let Some(shard) = self.shard {
            header.text("shard", shard.to_string());
        }
        header.text("counts", to_json(&self.counts)?);
        header.text("provenance", to_json(&self.provenance)?);
        header.tensor("slices", Dtype::F32, &values);
        if self.mask.is_some() {
            header.tensor("mask", Dtype::F32, &mask);
        }
        header.write(out)?;
        st::write_f32s(out, &self.values)?;
        st::write_f32s(out, self.mask.as_deref().unwrap_or_default())
    }

    /// Writes the file atomically; errors name the file.
    pub fn write(&self, path: &Path) -> Result<()> {
        let write = || -> Result<()> {
            let mut file = AtomicFile::create(path)?;
            self.write_to(&mut file)?;
            file.commit()?;
            Ok(())
        };
        write().map_err(|e| e.in_file(path))
    }

    /// Reads a file written by [`ReferenceSet::write`] of any kind; errors name the file.
    pub fn read(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|e| GiloError::Io(e).in_file(path))?;
        Self::parse(&bytes).map_err(|e| e.in_file(path))
    }

    /// Parses the bytes of a reference file. Declared shapes are checked against the bytes
    /// present before anything is allocated for them.
    pub fn parse(bytes: &[u8]) -> Result<Self> {
        let file = st::open(bytes, REFERENCE_TAG, true)?;
        let text = |key: &str| file.text(key).ok_or_else(|| bad(format!("metadata lacks \"{key}\"")));
        if text("version")? != VERSION {
            return Err(bad(format!("unsupported {REFERENCE_TAG} version {:?}", text("version")?)));
        }
        let mut set = Self {
            kind: text("kind")?.to_string(),
            layout: from_json("layout", text("layout")?)?,
            shard: file.text("shard").map(str::parse).transpose()?,
            values: Vec::new(),
            mask: None,
            counts: from_json("counts", text("counts")?)?,
            provenance: from_json("provenance", text("provenance")?)?,
        };
        let (values, mask) = set.shapes()?;
        set.values = read_f32s(&file, "slices", &values)?.ok_or_else(|| bad("missing tensor \"slices\""))?;
        set.mask = read_f32s(&file, "mask", &mask)?;
        set.check()?;
        Ok(set)
    }

    /// Checks that this reference is of `kind`.
    pub fn expect_kind(&self, kind: &str) -> Result<()> {
        if self.kind != kind {
            return Err(bad(format!("this is a \"{}\" reference, not a \"{kind}\" one", self.kind)));
        }
        Ok(())
    }
}

/// Parses the JSON text of metadata `key`.
fn from_json<T: DeserializeOwned>(key: &str, text: &str) -> Result<T> {
    serde_json::from_str(text).map_err(|e| bad(format!("metadata \"{key}\": {e}")))
}

/// The F32 tensor `name`, which must have exactly `shape`, or `None` if the file lacks it.
fn read_f32s(file: &st::Parsed<'_>, name: &str, shape: &[usize]) -> Result<Option<Vec<f32>>> {
    let Some(t) = file.tensor(name) else { return Ok(None) };
    if t.dtype() != Dtype::F32 || t.shape() != shape {
        return Err(bad(format!("tensor \"{name}\" is {:?} {:?}, expected F32 {shape:?}", t.dtype(), t.shape())));
    }
    Ok(Some(t.data().chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()))
}

/// The JSON text of a metadata value.
fn to_json<T: Serialize>(value: &T) -> Result<String> {
    serde_json::to_string(value).map_err(|e| bad(format!("cannot encode metadata: {e}")))
}
