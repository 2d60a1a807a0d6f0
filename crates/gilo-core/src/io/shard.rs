//! Shards of a precompute: part `K` of `N` owns the work units `u` with `u mod N = K`.
//!
//! The units are interleaved rather than cut into blocks because the cost of a unit varies
//! smoothly over a grid (a pixel outside a domain costs nothing, one near the boundary little,
//! one deep inside most), so every part gets a fair share of each region.

use crate::error::{GiloError, Result};
use std::fmt;
use std::str::FromStr;

/// Part `index` of `count` of a sharded precompute (written `K/N`, `0 ≤ K < N`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Shard {
    index: u32,
    count: u32,
}

impl Shard {
    /// The whole run as its only part, `0/1`.
    pub const WHOLE: Shard = Shard { index: 0, count: 1 };

    /// Part `index` of `count`, checking `count ≥ 1` and `index < count`.
    pub fn new(index: u32, count: u32) -> Result<Self> {
        if count == 0 || index >= count {
            return Err(GiloError::InvalidArgument(format!("shard {index}/{count}: need 0 ≤ K < N")));
        }
        Ok(Self { index, count })
    }

    /// `K`.
    pub fn index(&self) -> u32 {
        self.index
    }

    /// `N`.
    pub fn count(&self) -> u32 {
        self.count
    }

    /// How many of `units` work units this part owns.
    pub fn len(&self, units: usize) -> usize {
        let (k, n) = (self.index as usize, self.count as usize);
        units.saturating_sub(k).div_ceil(n)
    }

    /// The work units of this part among `0..units`, in increasing order.
    pub fn units(&self, units: usize) -> impl Iterator<Item = usize> + use<> {
        (self.index as usize..units).step_by(self.count as usize)
    }
}

impl FromStr for Shard {
    type Err = GiloError;

    /// Parses `K/N`.
    fn from_str(text: &str) -> Result<Self> {
        let bad = || GiloError::InvalidArgument(format!("shard \"{text}\" must look like K/N with 0 ≤ K < N"));
        let (k, n) = text.split_once('/').ok_or_else(bad)?;
        let (k, n) = (k.trim().parse().map_err(|_| bad())?, n.trim().parse().map_err(|_| bad())?);
        Self::new(k, n).map_err(|_| bad())
    }
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parts_cover_every_unit_once() {
        for count in [1u32, 3, 7] {
            let mut seen = [0u32; 50];
            for index in 0..count {
                let s = Shard::new(index, count).unwrap();
                let units: Vec<usize> = s.units(50).collect();
                assert_eq!(units.len(), s.len(50));
                units.iter().for_each(|&u| seen[u] += 1);
                assert_eq!(s.to_string().parse::<Shard>().unwrap(), s);
            }
            assert!(seen.iter().all(|&c| c == 1));
        }
        // More parts than units: the last parts are empty.
        assert_eq!((Shard::new(0, 9).unwrap().len(3), Shard::new(5, 9).unwrap().len(3)), (1, 0));
        for bad in ["3/3", "1", "a/2", "0/0", "-1/2"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
    }
}
