//! The WGSL stages in `shaders/`, each prefixed with `shaders/common.wgsl`, and their naga
//! validation (run by `cargo test` without any adapter).

use gilo_core::{GiloError, Result};

/// `shaders/common.wgsl`: the lobe struct and per-lobe/per-pixel functions.
pub const COMMON: &str = include_str!("../../../shaders/common.wgsl");

/// One pipeline stage: its file name, source and entry points.
#[derive(Debug, Clone, Copy)]
pub struct Stage {
    /// File name under `shaders/`.
    pub file: &'static str,
    /// Stage source (without the common prefix).
    pub source: &'static str,
    /// Compute entry points it defines.
    pub entry_points: &'static [&'static str],
}

/// Binning (count and emit passes).
pub const BIN: Stage =
    Stage { file: "bin.wgsl", source: include_str!("../../../shaders/bin.wgsl"), entry_points: &["count", "emit"] };
/// Exclusive prefix sum.
pub const SCAN: Stage = Stage {
    file: "scan.wgsl",
    source: include_str!("../../../shaders/scan.wgsl"),
    entry_points: &["scan_blocks", "add_sums"],
};
/// Per-tile segment sort.
pub const SORT: Stage =
    Stage { file: "sort.wgsl", source: include_str!("../../../shaders/sort.wgsl"), entry_points: &["sort_tiles"] };
/// Per-tile gather (forward).
pub const GATHER: Stage =
    Stage { file: "gather.wgsl", source: include_str!("../../../shaders/gather.wgsl"), entry_points: &["gather"] };
/// Per-lobe gradient gather (backward).
pub const BACKWARD: Stage = Stage {
    file: "backward.wgsl",
    source: include_str!("../../../shaders/backward.wgsl"),
    entry_points: &["backward"],
};

/// Every stage, in pipeline order.
pub const STAGES: [Stage; 5] = [BIN, SCAN, SORT, GATHER, BACKWARD];

impl Stage {
    /// The full module source: `common.wgsl` followed by the stage.
    pub fn module_source(&self) -> String {
        format!("{COMMON}\n{}", self.source)
    }

    /// Parses and validates the module with naga, checking that every entry point exists.
    pub fn validate(&self) -> Result<naga::Module> {
        let src = self.module_source();
        let module = naga::front::wgsl::parse_str(&src).map_err(|e| {
            GiloError::Format(format!("shaders/{}: {}", self.file, e.emit_to_string_with_path(&src, self.file)))
        })?;
        naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::empty())
            .validate(&module)
            .map_err(|e| {
                GiloError::Format(format!(
                    "shaders/{}: validation: {}",
                    self.file,
                    e.emit_to_string_with_path(&src, self.file)
                ))
            })?;
        for ep in self.entry_points {
            if !module.entry_points.iter().any(|e| e.name == *ep) {
                return Err(GiloError::Format(format!("shaders/{}: missing entry point {ep}", self.file)));
            }
        }
        Ok(module)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_shader_parses_and_validates() {
        for stage in STAGES {
            if let Err(e) = stage.validate() {
                panic!("{e}");
            }
        }
    }

    #[test]
    fn shared_struct_matches_rust_layout() {
        // The WGSL Lobe is 64 bytes with `w` at offset 48, as RasterLobe.
        assert_eq!(std::mem::size_of::<crate::lobe::RasterLobe>(), 64);
        assert_eq!(std::mem::offset_of!(crate::lobe::RasterLobe, w), 48);
        let m = BIN.validate().unwrap();
        let lobe = m.types.iter().find(|(_, t)| t.name.as_deref() == Some("Lobe")).map(|(h, _)| h).unwrap();
        let mut layouter = naga::proc::Layouter::default();
        layouter.update(m.to_ctx()).unwrap();
        assert_eq!(layouter[lobe].size, 64);
    }
}
