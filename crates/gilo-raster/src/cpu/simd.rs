//! Runtime choice of the instruction set for the CPU kernels (no `-C target-cpu=native`).
//!
//! The kernels are written once as plain loops over 16-lane arrays; they are compiled three
//! times, for the x86-64 baseline (SSE2), AVX2 and AVX-512F, through `#[target_feature]`
//! wrappers, and the widest level the CPU reports is used. They contain no FMA, so every level
//! produces the same bits.

use std::sync::OnceLock;

/// An instruction-set level the CPU kernels are compiled for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum SimdLevel {
    /// Whatever the compilation target guarantees (SSE2 on x86-64).
    Baseline,
    /// 256-bit AVX2.
    Avx2,
    /// 512-bit AVX-512F.
    Avx512,
}

impl SimdLevel {
    /// The widest level this CPU supports (cached after the first call).
    pub fn detect() -> SimdLevel {
        static LEVEL: OnceLock<SimdLevel> = OnceLock::new();
        *LEVEL.get_or_init(|| {
            #[cfg(target_arch = "x86_64")]
            {
                if is_x86_feature_detected!("avx512f") {
                    return SimdLevel::Avx512;
                }
                if is_x86_feature_detected!("avx2") {
                    return SimdLevel::Avx2;
                }
            }
            SimdLevel::Baseline
        })
    }

    /// Every level this CPU can run, narrowest first.
    pub fn available() -> Vec<SimdLevel> {
        let top = Self::detect();
        [SimdLevel::Baseline, SimdLevel::Avx2, SimdLevel::Avx512].into_iter().filter(|l| *l <= top).collect()
    }

    /// f32 lanes per vector register at this level (4, 8 or 16).
    pub fn lanes(&self) -> usize {
        match self {
            SimdLevel::Baseline => 4,
            SimdLevel::Avx2 => 8,
            SimdLevel::Avx512 => 16,
        }
    }
}
