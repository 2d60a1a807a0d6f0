//! Seeded random streams per (seed, pass, vertex): each vertex of each pass draws from its own
//! SplitMix64 stream ([`Rng`]), so results do not depend on the thread count or the sharding.

use gilo_core::synthetic::Rng;

/// Xored into the seed of the reference's streams, so that a transport and a reference run
/// with the same seed draw independent numbers.
pub const REFERENCE_SALT: u64 = 0x5EED_0000_4EF5_0000;

/// The stream of `vertex` in pass `pass`: the seed and pass mixed through one generator, then
/// the vertex index through a second, whose first output is skipped.
pub fn vertex_stream(seed: u64, pass: u64, vertex: usize) -> Rng {
    let mut mix = Rng::new(seed ^ pass.wrapping_mul(0xD1B5_4A32_D192_ED03));
    let base = mix.next_u64();
    let mut rng = Rng::new(base ^ (vertex as u64).wrapping_mul(0xA24B_AED4_963E_E407));
    rng.next_u64();
    rng
}
