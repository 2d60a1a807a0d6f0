//! GPU backward: one workgroup per lobe (backward.wgsl), lobes in chunks under the binding limit.

use super::context::GpuContext;
use super::forward::GridParams;
use crate::cpu::{RawGrad, RawGradF32};
use crate::lobe::RasterLobe;
use crate::tiles::TileGrid;
use bytemuck::{Pod, Zeroable};
use gilo_core::Result;

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct BackParams {
    grid: GridParams,
    n_lobes: u32,
    channels: u32,
    use_mask: u32,
    pad: u32,
}

impl GpuContext {
    /// Per-lobe raw gradient sums of `lobes` against `dl` (a W×H×C buffer on the GPU).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn backward_lobes(
        &self,
        lobes: &[RasterLobe],
        grid: &TileGrid,
        channels: usize,
        mask: Option<&wgpu::Buffer>,
        dummy: &wgpu::Buffer,
        dl: &wgpu::Buffer,
        binding: u64,
    ) -> Result<Vec<RawGrad>> {
        let per = (binding / 64).max(1) as usize;
        let mut out = Vec::with_capacity(lobes.len());
        for chunk in lobes.chunks(per) {
            let n = chunk.len() as u32;
            let lobe_buf = self.storage_init("lobes", bytemuck::cast_slice(chunk), wgpu::BufferUsages::empty());
            let grads = self.storage_zeroed("grads", n as u64 * 48);
            let params = self.uniform(&BackParams {
                grid: grid.into(),
                n_lobes: n,
                channels: channels as u32,
                use_mask: mask.is_some() as u32,
                pad: 0,
            });
            let bind =
                self.bind(&self.pipelines.backward_layout, &[&params, &lobe_buf, mask.unwrap_or(dummy), dl, &grads]);
            let mut enc = self.encoder();
            self.dispatch(&mut enc, &self.pipelines.backward, &bind, n);
            let raw: Vec<RawGradF32> = self.read(enc, &grads, 0, n as u64 * 48)?;
            out.extend(raw.into_iter().map(RawGrad::from));
        }
        Ok(out)
    }
}
