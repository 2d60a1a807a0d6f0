//! CPU binning: count → exclusive prefix sum → emit → per-tile sort, the same stages as
//! `shaders/bin.wgsl`, `scan.wgsl` and `sort.wgsl`.

use crate::lobe::RasterLobe;
use crate::tiles::{TileGrid, for_each_tile};
use rayon::prelude::*;
use std::ops::Range;
use std::sync::atomic::{AtomicU32, Ordering};

/// Per-tile lobe lists: tile `t` holds `lobes[offsets[t]..offsets[t+1]]`, ascending.
#[derive(Debug, Clone, Default)]
pub struct Bins {
    /// `T + 1` offsets into `lobes`.
    pub offsets: Vec<u32>,
    /// Lobe indices (into the lobe slice that was binned), grouped by tile.
    pub lobes: Vec<u32>,
}

impl Bins {
    /// The lobe list of tile `t`.
    pub fn tile(&self, t: usize) -> &[u32] {
        &self.lobes[self.offsets[t] as usize..self.offsets[t + 1] as usize]
    }

    /// Number of (tile, lobe) pairs.
    pub fn pairs(&self) -> usize {
        self.lobes.len()
    }
}

/// Count stage: `counts[t]` = number of lobes whose support hits tile `t`; returns the total.
pub fn count(lobes: &[RasterLobe], grid: &TileGrid) -> (Vec<u32>, u64) {
    let counts: Vec<AtomicU32> = (0..grid.len()).map(|_| AtomicU32::new(0)).collect();
    lobes.par_iter().with_min_len(256).for_each(|l| {
        for_each_tile(l, grid, |t| {
            counts[t as usize].fetch_add(1, Ordering::Relaxed);
        })
    });
    let counts: Vec<u32> = counts.into_iter().map(AtomicU32::into_inner).collect();
    let total = counts.iter().map(|&c| c as u64).sum();
    (counts, total)
}

/// Scan stage: exclusive prefix sum with the total appended (`len + 1` entries).
pub fn exclusive_scan(counts: &[u32]) -> Vec<u32> {
    let mut out = Vec::with_capacity(counts.len() + 1);
    let mut acc = 0u32;
    out.push(0);
    for &c in counts {
        acc += c;
        out.push(acc);
    }
    out
}

/// Emit + sort stages: writes each lobe index into its tiles' lists (atomic cursors, any order),
/// then sorts every list ascending so that gathers run in lobe-index order.
pub fn emit_sorted(lobes: &[RasterLobe], grid: &TileGrid, offsets: Vec<u32>) -> Bins {
    let total = *offsets.last().unwrap_or(&0) as usize;
    let slots: Vec<AtomicU32> = (0..total).map(|_| AtomicU32::new(0)).collect();
    let cursor: Vec<AtomicU32> = (0..grid.len()).map(|_| AtomicU32::new(0)).collect();
    lobes.par_iter().enumerate().with_min_len(256).for_each(|(k, l)| {
        for_each_tile(l, grid, |t| {
            let slot = offsets[t as usize] + cursor[t as usize].fetch_add(1, Ordering::Relaxed);
            slots[slot as usize].store(k as u32, Ordering::Relaxed);
        })
    });
    let mut list: Vec<u32> = slots.into_iter().map(AtomicU32::into_inner).collect();
    // Split into per-tile segments and sort each one.
    let mut segments = Vec::with_capacity(grid.len());
    let mut rest: &mut [u32] = &mut list;
    for t in 0..grid.len() {
        let (seg, tail) = rest.split_at_mut((offsets[t + 1] - offsets[t]) as usize);
        segments.push(seg);
        rest = tail;
    }
    segments.into_par_iter().for_each(|s| s.sort_unstable());
    Bins { offsets, lobes: list }
}

/// Bins `lobes` in ranges of at most `max_pairs` (tile, lobe) pairs, calling `f(range, bins)` for
/// each range in order (`bins` index lobes relative to `range.start`). A range whose pair count exceeds
/// the budget is split in halves, so memory stays bounded; a single lobe is always accepted.
pub fn bin_ranges(lobes: &[RasterLobe], grid: &TileGrid, max_pairs: u64, f: &mut dyn FnMut(Range<usize>, &Bins)) {
    fn go(lobes: &[RasterLobe], start: usize, grid: &TileGrid, max_pairs: u64, f: &mut dyn FnMut(Range<usize>, &Bins)) {
        if lobes.is_empty() {
            return;
        }
        let (counts, total) = count(lobes, grid);
        if total > max_pairs && lobes.len() > 1 {
            let mid = lobes.len() / 2;
            go(&lobes[..mid], start, grid, max_pairs, f);
            go(&lobes[mid..], start + mid, grid, max_pairs, f);
            return;
        }
        let bins = emit_sorted(lobes, grid, exclusive_scan(&counts));
        f(start..start + lobes.len(), &bins);
    }
    go(lobes, 0, grid, max_pairs, f)
}
