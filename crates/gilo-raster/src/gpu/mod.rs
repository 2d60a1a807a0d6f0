//! The wgpu backend: the WGSL stages of `shaders/` driven in image bands and lobe batches that
//! respect the device's per-binding limit (128 MiB on lavapipe), with 2D dispatches past 65,535
//! workgroups and every wait bounded by a timeout.

pub mod backward;
pub mod context;
pub mod forward;

pub use context::{Availability, GpuContext, context, gpu_error, gpu_required};

use crate::cpu::ForwardStats;
use crate::grad::LobeGrads;
use crate::lobe::{Prepared, RasterLobe};
use crate::options::Job;
use crate::tiles::{TILE, TileGrid, tile_rect};
use forward::Budget;
use gilo_core::{GiloError, Result};

/// Rows per band so that `bytes_per_row · rows ≤ binding` (a multiple of 16, at least 16).
fn band_rows(height: u32, bytes_per_row: u64, binding: u64) -> Result<u32> {
    let rows = (binding / bytes_per_row.max(1)) as u32 / TILE * TILE;
    if rows == 0 {
        return Err(GiloError::InvalidArgument(format!(
            "a 16-row band of {bytes_per_row} bytes per row exceeds the GPU binding budget {binding}"
        )));
    }
    Ok(rows.min(height.next_multiple_of(TILE)))
}

/// The lobes (in order) whose support reaches the rows of `grid`, with their mixture indices.
fn band_lobes(prepared: &Prepared, grid: &TileGrid) -> (Vec<RasterLobe>, Vec<u32>) {
    prepared
        .lobes
        .iter()
        .zip(&prepared.source)
        .filter(|(l, _)| tile_rect(l, grid).is_some())
        .map(|(l, s)| (*l, *s))
        .unzip()
}

impl GpuContext {
    fn scoped<T>(&self, f: impl FnOnce() -> Result<T>) -> Result<T> {
        let _guard = self.lock.lock().map_err(|_| gpu_error("a previous GPU job panicked"))?;
        let validation = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let oom = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let out = f();
        let oom = pollster::block_on(oom.pop());
        let validation = pollster::block_on(validation.pop());
        if let Some(e) = oom {
            return Err(gpu_error(format!("out of memory: {e}")));
        }
        if let Some(e) = validation {
            return Err(gpu_error(format!("validation: {e}")));
        }
        out
    }

    /// Forward render of `job` on this device: interleaved W×H×C samples and work counters.
    pub(crate) fn render(&self, job: &Job<'_>) -> Result<(Vec<f32>, ForwardStats)> {
        self.scoped(|| {
            let frame = &job.frame;
            let (w, c) = (frame.width as u64, job.mixture.channels());
            let binding = self.binding_limit(job.tuning.max_binding_bytes);
            let budget = Budget { binding, max_pairs: job.tuning.max_pairs };
            let rows = band_rows(frame.height, w * c as u64 * 4, binding)?;
            let mut image = vec![0.0f32; frame.pixels() * c];
            let mut stats = ForwardStats::default();
            let dummy = self.storage_zeroed("dummy", 4);
            let prepared = job.prepare(frame)?;
            for r0 in (0..frame.height).step_by(rows as usize) {
                let r1 = (r0 + rows).min(frame.height);
                let grid = TileGrid::band(frame.width, r1 - r0, r0);
                let (lobes, _) = band_lobes(&prepared, &grid);
                let bytes = grid.width as u64 * grid.height as u64 * c as u64 * 4;
                let img = self.storage_zeroed("image", bytes);
                let mask = job
                    .mask_rows(r0, r1)
                    .map(|m| self.storage_init("mask", bytemuck::cast_slice(m), wgpu::BufferUsages::empty()));
                self.forward_batch(&lobes, &grid, c, mask.as_ref(), &dummy, &img, budget, &mut stats)?;
                let out: Vec<f32> = self.read(self.encoder(), &img, 0, bytes)?;
                let start = r0 as usize * w as usize * c;
                image[start..start + out.len()].copy_from_slice(&out);
            }
            Ok((image, stats))
        })
    }

    /// Backward pass of `job` against `dl` (interleaved W×H×C ∂L/∂image) on this device.
    pub(crate) fn backward(&self, job: &Job<'_>, dl: &[f32]) -> Result<LobeGrads> {
        self.scoped(|| {
            let frame = &job.frame;
            let (w, c) = (frame.width as u64, job.mixture.channels());
            let binding = self.binding_limit(job.tuning.max_binding_bytes);
            let rows = band_rows(frame.height, w * c as u64 * 4, binding)?;
            let mut grads = LobeGrads::zeros(job.mixture.len(), c);
            let dummy = self.storage_zeroed("dummy", 4);
            let prepared = job.prepare(frame)?;
            for r0 in (0..frame.height).step_by(rows as usize) {
                let r1 = (r0 + rows).min(frame.height);
                let grid = TileGrid::band(frame.width, r1 - r0, r0);
                let (lobes, source) = band_lobes(&prepared, &grid);
                if lobes.is_empty() {
                    continue;
                }
                let span = r0 as usize * w as usize * c..r1 as usize * w as usize * c;
                let dl_buf = self.storage_init("dl", bytemuck::cast_slice(&dl[span]), wgpu::BufferUsages::empty());
                let mask = job
                    .mask_rows(r0, r1)
                    .map(|m| self.storage_init("mask", bytemuck::cast_slice(m), wgpu::BufferUsages::empty()));
                let raw = self.backward_lobes(&lobes, &grid, c, mask.as_ref(), &dummy, &dl_buf, binding)?;
                for (k, r) in raw.iter().enumerate() {
                    grads.add_raw(source[k] as usize, r, job.mixture, frame, job.filter);
                }
            }
            Ok(grads)
        })
    }
}
