//! GPU forward pipeline: count → scan → emit → sort → gather per lobe batch, in image bands that
//! respect the per-binding limit (128 MiB on lavapipe) and with 2D dispatches.

use super::context::{GpuContext, gpu_error};
use crate::cpu::ForwardStats;
use crate::lobe::RasterLobe;
use crate::tiles::TileGrid;
use bytemuck::{Pod, Zeroable};
use gilo_core::{GiloError, Result};

/// Lobes per sort segment (`SORT_BLOCK` in sort.wgsl): 2^11.
pub const SORT_SHIFT: u32 = 11;
/// Most sub-blocks per batch, so a batch holds at most 256·2048 = 524,288 lobes.
pub const MAX_SUB: u32 = 256;

/// `struct Grid` of common.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub(crate) struct GridParams {
    width: u32,
    height: u32,
    row0: u32,
    tiles_x: u32,
}

impl From<&TileGrid> for GridParams {
    fn from(g: &TileGrid) -> Self {
        Self { width: g.width, height: g.height, row0: g.row0, tiles_x: g.tiles_x }
    }
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct BinParams {
    grid: GridParams,
    n_lobes: u32,
    n_sub: u32,
    sub_shift: u32,
    pad: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct ScanParams {
    n: u32,
    pad: [u32; 3],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct SortParams {
    n_tiles: u32,
    n_sub: u32,
    pad: [u32; 2],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct GatherParams {
    grid: GridParams,
    n_tiles: u32,
    n_sub: u32,
    channels: u32,
    use_mask: u32,
}

/// Budget of one band's forward work on the GPU.
#[derive(Debug, Clone, Copy)]
pub struct Budget {
    /// Largest storage binding, bytes.
    pub binding: u64,
    /// Most (tile, lobe) pairs per batch.
    pub max_pairs: u64,
}

impl GpuContext {
    /// Records an in-place exclusive scan of `n` u32 in `data` (multi-level, 256 per block).
    fn record_scan(&self, enc: &mut wgpu::CommandEncoder, data: &wgpu::Buffer, n: u32) {
        let p = &self.pipelines;
        let blocks = n.div_ceil(256);
        let sums = self.storage_zeroed("scan sums", blocks as u64 * 4);
        let params = self.uniform(&ScanParams { n, pad: [0; 3] });
        let bind = self.bind(&p.scan_layout, &[&params, data, &sums]);
        self.dispatch(enc, &p.scan_blocks, &bind, blocks);
        if blocks > 1 {
            self.record_scan(enc, &sums, blocks);
            self.dispatch(enc, &p.add_sums, &bind, blocks);
        }
    }

    /// Splats `lobes` (already prepared for this band) into `image` (W×H×C f32 on the GPU),
    /// splitting the batch when it would exceed the budget. Adds to `stats`.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn forward_batch(
        &self,
        lobes: &[RasterLobe],
        grid: &TileGrid,
        channels: usize,
        mask: Option<&wgpu::Buffer>,
        dummy: &wgpu::Buffer,
        image: &wgpu::Buffer,
        budget: Budget,
        stats: &mut ForwardStats,
    ) -> Result<()> {
        if lobes.is_empty() {
            return Ok(());
        }
        let tiles = grid.len() as u64;
        let max_sub = (budget.binding / 4 / tiles).clamp(0, MAX_SUB as u64);
        if max_sub == 0 {
            return Err(GiloError::InvalidArgument(format!(
                "{tiles} tiles exceed the GPU binding budget of {} bytes",
                budget.binding
            )));
        }
        let max_lobes = (max_sub << SORT_SHIFT).min(budget.binding / 64) as usize;
        if lobes.len() > max_lobes {
            for chunk in lobes.chunks(max_lobes) {
                self.forward_batch(chunk, grid, channels, mask, dummy, image, budget, stats)?;
            }
            return Ok(());
        }
        let p = &self.pipelines;
        let n = lobes.len() as u32;
        let n_sub = n.div_ceil(1 << SORT_SHIFT);
        let ts = grid.len() as u32 * n_sub;
        let lobe_buf = self.storage_init("lobes", bytemuck::cast_slice(lobes), wgpu::BufferUsages::empty());
        let counts = self.storage_zeroed("counts", ts as u64 * 4);
        let offsets = self.storage_zeroed("offsets", ts as u64 * 4);
        let cursor = self.storage_zeroed("cursor", ts as u64 * 4);
        let bin_params =
            self.uniform(&BinParams { grid: grid.into(), n_lobes: n, n_sub, sub_shift: SORT_SHIFT, pad: 0 });
        let lobe_groups = n.div_ceil(256);
        // Count and scan, then read the total back to size the pair list.
        let mut enc = self.encoder();
        {
            let placeholder = self.storage_zeroed("pairs placeholder", 4);
            let bind = self.bind(&p.bin_layout, &[&bin_params, &lobe_buf, &counts, &offsets, &cursor, &placeholder]);
            self.dispatch(&mut enc, &p.count, &bind, lobe_groups);
        }
        enc.copy_buffer_to_buffer(&counts, 0, &offsets, 0, ts as u64 * 4);
        self.record_scan(&mut enc, &offsets, ts);
        let total_buf = self.storage_zeroed("total", 8);
        let last = (ts as u64 - 1) * 4;
        enc.copy_buffer_to_buffer(&offsets, last, &total_buf, 0, 4);
        enc.copy_buffer_to_buffer(&counts, last, &total_buf, 4, 4);
        let t: Vec<u32> = self.read(enc, &total_buf, 0, 8)?;
        let total = t[0] as u64 + t[1] as u64;
        let cap = budget.max_pairs.min(budget.binding / 4);
        if total > cap && lobes.len() > 1 {
            let mid = lobes.len() / 2;
            self.forward_batch(&lobes[..mid], grid, channels, mask, dummy, image, budget, stats)?;
            return self.forward_batch(&lobes[mid..], grid, channels, mask, dummy, image, budget, stats);
        }
        if total > budget.binding / 4 {
            return Err(gpu_error(format!("one lobe needs {total} tile pairs, over the binding budget")));
        }
        stats.lobes += n as u64;
        stats.pairs += total;
        stats.evaluations += total * 256;
        stats.chunks += 1;
        if total == 0 {
            return Ok(());
        }
        let pairs = self.storage_zeroed("pairs", total * 4);
        let mut enc = self.encoder();
        let bind = self.bind(&p.bin_layout, &[&bin_params, &lobe_buf, &counts, &offsets, &cursor, &pairs]);
        self.dispatch(&mut enc, &p.emit, &bind, lobe_groups);
        let sort_params = self.uniform(&SortParams { n_tiles: grid.len() as u32, n_sub, pad: [0; 2] });
        let bind = self.bind(&p.sort_layout, &[&sort_params, &counts, &offsets, &pairs]);
        self.dispatch(&mut enc, &p.sort, &bind, grid.len() as u32);
        let gather_params = self.uniform(&GatherParams {
            grid: grid.into(),
            n_tiles: grid.len() as u32,
            n_sub,
            channels: channels as u32,
            use_mask: mask.is_some() as u32,
        });
        let bind = self.bind(
            &p.gather_layout,
            &[&gather_params, &lobe_buf, &counts, &offsets, &pairs, mask.unwrap_or(dummy), image],
        );
        self.dispatch(&mut enc, &p.gather, &bind, grid.len() as u32);
        self.submit_wait(enc)
    }
}
