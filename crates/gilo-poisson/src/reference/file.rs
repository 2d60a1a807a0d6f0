//! The reference file: a [`ReferenceSet`] of kind [`KIND`] with one channel, the z bins as its
//! slices (`slices[b][j][i][0]` is `P_b` at pixel `(i, j)`), the interior mask, the counts of
//! [`WosCounts`] and a [`WosProvenance`]. Files of the older `gilo-poisson-reference` format
//! (see `legacy.rs`) read as well.

use super::{ReferenceVolume, legacy};
use crate::domain::ZSpan;
use crate::wos::{WosCounts, WosOptions};
use gilo_core::io::{ReferenceSet, SliceLayout};
use gilo_core::{GiloError, Result};
use gilo_image::Image;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// The kind tag of Poisson WoS references.
pub const KIND: &str = "poisson-wos";

/// What determines a WoS reference besides its layout: every part of a sharded run has the same.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WosProvenance {
    /// The domain's JSON; `None` for references converted from the older format.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub domain: Option<String>,
    /// `(x0, y0, x1, y1)` of the pixel grid.
    pub bbox: [f64; 4],
    /// Walks per interior pixel.
    pub walks: u32,
    /// The spans of `z`, one per boundary curve.
    pub z_spans: Vec<ZSpan>,
    /// Seed of the per-pixel streams.
    pub seed: u64,
    /// Walk parameters.
    pub options: WosOptions,
}

const COUNTS: [&str; 4] = ["walks", "steps", "capped", "pixels"];

impl WosCounts {
    /// The counts by name, for [`ReferenceSet::counts`].
    pub fn to_map(&self) -> BTreeMap<String, u64> {
        COUNTS.iter().map(|k| k.to_string()).zip([self.walks, self.steps, self.capped, self.pixels]).collect()
    }

    /// The counts from [`WosCounts::to_map`]'s names; a missing or extra name is an error.
    pub fn from_map(map: &BTreeMap<String, u64>) -> Result<Self> {
        let get = |k: &str| map.get(k).copied();
        match COUNTS.map(get) {
            [Some(walks), Some(steps), Some(capped), Some(pixels)] if map.len() == COUNTS.len() => {
                Ok(Self { walks, steps, capped, pixels })
            }
            _ => Err(GiloError::Format(format!("counts must be exactly {COUNTS:?}, got {:?}", map.keys()))),
        }
    }
}

impl ReferenceVolume {
    /// The reference as a complete [`ReferenceSet`] of kind [`KIND`].
    pub fn to_set(&self) -> ReferenceSet<WosProvenance> {
        ReferenceSet {
            kind: KIND.into(),
            layout: SliceLayout {
                slices: self.z_bins,
                height: self.height as usize,
                width: self.width as usize,
                channels: 1,
            },
            shard: None,
            values: self.slices.iter().flat_map(|s| s.data.iter().copied()).collect(),
            mask: Some(self.mask.clone()),
            counts: self.counts.to_map(),
            provenance: WosProvenance {
                domain: self.domain.clone(),
                bbox: self.bbox,
                walks: self.walks,
                z_spans: self.z_spans.clone(),
                seed: self.seed,
                options: self.options,
            },
        }
    }

    /// The reference held by a complete [`ReferenceSet`] of kind [`KIND`]; a part of a sharded
    /// run is an error (merge the parts first).
    pub fn from_set(set: ReferenceSet<WosProvenance>) -> Result<Self> {
        let bad = |m: String| GiloError::Format(m);
        set.expect_kind(KIND)?;
        if let Some(shard) = set.shard {
            return Err(bad(format!("this is part {shard} of a sharded reference: merge the parts first")));
        }
        let SliceLayout { slices: z_bins, height, width, channels } = set.layout;
        let (width, height) = match (u32::try_from(width), u32::try_from(height)) {
            (Ok(w), Ok(h)) if channels == 1 => (w, h),
            _ => return Err(bad(format!("a Poisson reference has one channel on a u32 grid, got {:?}", set.layout))),
        };
        let mask = set.mask.ok_or_else(|| bad("a Poisson reference needs a mask".into()))?;
        let slices = set
            .values
            .chunks_exact(width as usize * height as usize)
            .map(|d| Image::from_data(width, height, 1, d.to_vec()))
            .collect::<Result<Vec<_>>>()?;
        let p = set.provenance;
        ReferenceVolume {
            width,
            height,
            z_bins,
            bbox: p.bbox,
            slices,
            mask,
            walks: p.walks,
            z_spans: p.z_spans,
            seed: p.seed,
            options: p.options,
            counts: WosCounts::from_map(&set.counts)?,
            domain: p.domain,
        }
        .checked()
    }

    /// Writes the file of the [module docs](self), atomically; errors name the file.
    pub fn save(&self, path: &Path) -> Result<()> {
        self.to_set().write(path)
    }

    /// Reads a complete reference file, of this format or the older one; errors name the file.
    pub fn load(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|e| GiloError::Io(e).in_file(path))?;
        let volume = if legacy::is_legacy(&bytes) {
            legacy::parse(&bytes)
        } else {
            ReferenceSet::parse(&bytes).and_then(Self::from_set)
        };
        volume.map_err(|e| e.in_file(path))
    }
}
