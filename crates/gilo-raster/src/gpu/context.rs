//! The wgpu device: adapter choice, compiled pipelines, buffer helpers, and polling with a timeout.

use crate::shaders::{self, Stage};
use gilo_core::{GiloError, Result};
use std::sync::{Arc, Mutex, OnceLock, mpsc};
use std::time::Duration;
use wgpu::util::DeviceExt;

/// Environment variable: when `1`, GPU tests fail (instead of skipping) without an adapter.
pub const REQUIRE_GPU_ENV: &str = "GILO_REQUIRE_GPU";
/// Environment variable: seconds to wait for one GPU submission (default 300).
pub const TIMEOUT_ENV: &str = "GILO_GPU_TIMEOUT_S";
/// Lavapipe's limit per storage binding; never bind more than this at once.
pub const MAX_BINDING_BYTES: u64 = 128 << 20;

/// A GPU failure (device, validation, map or timeout), as a gilo error.
pub fn gpu_error(what: impl std::fmt::Display) -> GiloError {
    GiloError::Io(std::io::Error::other(format!("GPU: {what}")))
}

/// True when `GILO_REQUIRE_GPU=1`.
pub fn gpu_required() -> bool {
    std::env::var(REQUIRE_GPU_ENV).is_ok_and(|v| v == "1")
}

/// The compiled compute pipelines, one per entry point.
#[derive(Debug)]
pub struct Pipelines {
    /// bin.wgsl `count` and `emit`, sharing one layout.
    pub count: wgpu::ComputePipeline,
    /// bin.wgsl `emit`.
    pub emit: wgpu::ComputePipeline,
    /// Layout of bin.wgsl.
    pub bin_layout: wgpu::BindGroupLayout,
    /// scan.wgsl `scan_blocks`.
    pub scan_blocks: wgpu::ComputePipeline,
    /// scan.wgsl `add_sums`.
    pub add_sums: wgpu::ComputePipeline,
    /// Layout of scan.wgsl.
    pub scan_layout: wgpu::BindGroupLayout,
    /// sort.wgsl `sort_tiles`.
    pub sort: wgpu::ComputePipeline,
    /// Layout of sort.wgsl.
    pub sort_layout: wgpu::BindGroupLayout,
    /// gather.wgsl `gather`.
    pub gather: wgpu::ComputePipeline,
    /// Layout of gather.wgsl.
    pub gather_layout: wgpu::BindGroupLayout,
    /// backward.wgsl `backward`.
    pub backward: wgpu::ComputePipeline,
    /// Layout of backward.wgsl.
    pub backward_layout: wgpu::BindGroupLayout,
}

/// One adapter's device and queue with the pipelines compiled.
#[derive(Debug)]
pub struct GpuContext {
    /// The device.
    pub device: wgpu::Device,
    /// Its queue.
    pub queue: wgpu::Queue,
    /// What the adapter says about itself.
    pub info: wgpu::AdapterInfo,
    /// The device limits.
    pub limits: wgpu::Limits,
    /// The pipelines.
    pub pipelines: Pipelines,
    /// How long one submission may take.
    pub timeout: Duration,
    /// Serialises use of the queue (one render at a time).
    pub lock: Mutex<()>,
}

impl GpuContext {
    /// Whether the adapter is a software rasteriser (llvmpipe/lavapipe, WARP): correct, but
    /// slower than the CPU path.
    pub fn is_software(&self) -> bool {
        self.info.device_type == wgpu::DeviceType::Cpu
    }
}

/// A binding entry: `None` for a uniform, `Some(read_only)` for a storage buffer.
fn layout(device: &wgpu::Device, label: &str, kinds: &[Option<bool>]) -> wgpu::BindGroupLayout {
    let entries: Vec<wgpu::BindGroupLayoutEntry> = kinds
        .iter()
        .enumerate()
        .map(|(i, k)| wgpu::BindGroupLayoutEntry {
            binding: i as u32,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: match k {
                    None => wgpu::BufferBindingType::Uniform,
                    Some(read_only) => wgpu::BufferBindingType::Storage { read_only: *read_only },
                },
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        })
        .collect();
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor { label: Some(label), entries: &entries })
}

fn pipeline(
    device: &wgpu::Device,
    stage: &Stage,
    module: &wgpu::ShaderModule,
    layout: &wgpu::BindGroupLayout,
    entry: &str,
) -> wgpu::ComputePipeline {
    let pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some(stage.file),
        bind_group_layouts: &[Some(layout)],
        immediate_size: 0,
    });
    device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(entry),
        layout: Some(&pl),
        module,
        entry_point: Some(entry),
        compilation_options: Default::default(),
        cache: None,
    })
}

impl Pipelines {
    fn new(device: &wgpu::Device) -> Result<Self> {
        let module = |stage: &Stage| -> Result<wgpu::ShaderModule> {
            stage.validate()?;
            Ok(device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(stage.file),
                source: wgpu::ShaderSource::Wgsl(stage.module_source().into()),
            }))
        };
        let (r, w, u) = (Some(true), Some(false), None);
        let bin_layout = layout(device, "bin", &[u, r, w, r, w, w]);
        let scan_layout = layout(device, "scan", &[u, w, w]);
        let sort_layout = layout(device, "sort", &[u, r, r, w]);
        let gather_layout = layout(device, "gather", &[u, r, r, r, r, r, w]);
        let backward_layout = layout(device, "backward", &[u, r, r, r, w]);
        let bin = module(&shaders::BIN)?;
        let scan = module(&shaders::SCAN)?;
        let sort = module(&shaders::SORT)?;
        let gather = module(&shaders::GATHER)?;
        let backward = module(&shaders::BACKWARD)?;
        Ok(Self {
            count: pipeline(device, &shaders::BIN, &bin, &bin_layout, "count"),
            emit: pipeline(device, &shaders::BIN, &bin, &bin_layout, "emit"),
            scan_blocks: pipeline(device, &shaders::SCAN, &scan, &scan_layout, "scan_blocks"),
            add_sums: pipeline(device, &shaders::SCAN, &scan, &scan_layout, "add_sums"),
            sort: pipeline(device, &shaders::SORT, &sort, &sort_layout, "sort_tiles"),
            gather: pipeline(device, &shaders::GATHER, &gather, &gather_layout, "gather"),
            backward: pipeline(device, &shaders::BACKWARD, &backward, &backward_layout, "backward"),
            bin_layout,
            scan_layout,
            sort_layout,
            gather_layout,
            backward_layout,
        })
    }
}

/// What [`context`] found.
#[derive(Debug, Clone)]
pub enum Availability {
    /// A device is ready.
    Ready(Arc<GpuContext>),
    /// No usable adapter (or device creation failed), with the reason.
    Unavailable(String),
}

/// The process-wide GPU context, created on first use (adapter request, device, pipelines).
pub fn context() -> Availability {
    static CTX: OnceLock<Availability> = OnceLock::new();
    CTX.get_or_init(|| match pollster::block_on(create()) {
        Ok(ctx) => {
            tracing::info!(
                adapter = %ctx.info.name,
                backend = ?ctx.info.backend,
                device_type = ?ctx.info.device_type,
                driver = %ctx.info.driver,
                "gilo-raster: GPU ready"
            );
            Availability::Ready(Arc::new(ctx))
        }
        Err(why) => Availability::Unavailable(why),
    })
    .clone()
}

async fn create() -> std::result::Result<GpuContext, String> {
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
        backends: wgpu::Backends::VULKAN,
        ..wgpu::InstanceDescriptor::new_without_display_handle()
    });
    let adapter = instance
        .request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            ..Default::default()
        })
        .await
        .map_err(|e| format!("no GPU adapter: {e}"))?;
    let info = adapter.get_info();
    let limits = adapter.limits();
    let (device, queue) = adapter
        .request_device(&wgpu::DeviceDescriptor {
            label: Some("gilo-raster"),
            required_features: wgpu::Features::empty(),
            required_limits: limits.clone(),
            ..Default::default()
        })
        .await
        .map_err(|e| format!("cannot open device on {}: {e}", info.name))?;
    let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
    let pipelines = Pipelines::new(&device).map_err(|e| e.to_string())?;
    if let Some(e) = scope.pop().await {
        return Err(format!("pipeline creation failed: {e}"));
    }
    let timeout = std::env::var(TIMEOUT_ENV).ok().and_then(|s| s.parse::<u64>().ok()).unwrap_or(300);
    Ok(GpuContext {
        device,
        queue,
        info,
        limits,
        pipelines,
        timeout: Duration::from_secs(timeout),
        lock: Mutex::new(()),
    })
}

/// Workgroup counts for `groups` groups as a 2D grid (x ≤ the per-dimension limit).
pub fn grid_2d(groups: u32, max_per_dim: u32) -> (u32, u32) {
    if groups <= max_per_dim { (groups.max(1), 1) } else { (max_per_dim, groups.div_ceil(max_per_dim)) }
}

impl GpuContext {
    /// Largest storage binding this backend uses: min(device limit, 128 MiB, `cap`).
    pub fn binding_limit(&self, cap: Option<u64>) -> u64 {
        let dev = self.limits.max_storage_buffer_binding_size.min(self.limits.max_buffer_size);
        dev.min(MAX_BINDING_BYTES).min(cap.unwrap_or(u64::MAX)) & !255
    }

    /// A storage buffer initialised with `data` (at least 4 bytes, so empty inputs can bind).
    pub fn storage_init(&self, label: &str, data: &[u8], extra: wgpu::BufferUsages) -> wgpu::Buffer {
        let zero = [0u8; 4];
        self.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents: if data.is_empty() { &zero } else { data },
            usage: wgpu::BufferUsages::STORAGE | extra,
        })
    }

    /// A zeroed storage buffer of `bytes` (rounded up to 4).
    pub fn storage_zeroed(&self, label: &str, bytes: u64) -> wgpu::Buffer {
        self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: bytes.max(4).next_multiple_of(4),
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    }

    /// A uniform buffer holding `data`.
    pub fn uniform<T: bytemuck::Pod>(&self, data: &T) -> wgpu::Buffer {
        self.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("params"),
            contents: bytemuck::bytes_of(data),
            usage: wgpu::BufferUsages::UNIFORM,
        })
    }

    /// A bind group binding `buffers` to slots 0, 1, ... of `layout`.
    pub fn bind(&self, layout: &wgpu::BindGroupLayout, buffers: &[&wgpu::Buffer]) -> wgpu::BindGroup {
        let entries: Vec<wgpu::BindGroupEntry> = buffers
            .iter()
            .enumerate()
            .map(|(i, b)| wgpu::BindGroupEntry { binding: i as u32, resource: b.as_entire_binding() })
            .collect();
        self.device.create_bind_group(&wgpu::BindGroupDescriptor { label: None, layout, entries: &entries })
    }

    /// Records one dispatch of `groups` workgroups (laid out in 2D when needed).
    pub fn dispatch(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        pipeline: &wgpu::ComputePipeline,
        bind: &wgpu::BindGroup,
        groups: u32,
    ) {
        if groups == 0 {
            return;
        }
        let (x, y) = grid_2d(groups, self.limits.max_compute_workgroups_per_dimension.min(65_535));
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor { label: None, timestamp_writes: None });
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, bind, &[]);
        pass.dispatch_workgroups(x, y, 1);
    }

    /// A fresh command encoder.
    pub fn encoder(&self) -> wgpu::CommandEncoder {
        self.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: None })
    }

    /// Submits `encoder` and waits for it (with the context's timeout).
    pub fn submit_wait(&self, encoder: wgpu::CommandEncoder) -> Result<()> {
        let idx = self.queue.submit([encoder.finish()]);
        self.device
            .poll(wgpu::PollType::Wait { submission_index: Some(idx), timeout: Some(self.timeout) })
            .map_err(|e| gpu_error(format!("waiting for the queue: {e}")))?;
        Ok(())
    }

    /// Copies `bytes` from `src` at `offset` into a staging buffer, waits, and returns them as `T`s.
    pub fn read<T: bytemuck::Pod>(
        &self,
        mut encoder: wgpu::CommandEncoder,
        src: &wgpu::Buffer,
        offset: u64,
        bytes: u64,
    ) -> Result<Vec<T>> {
        let size = bytes.next_multiple_of(4).max(4);
        let staging = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        encoder.copy_buffer_to_buffer(src, offset, &staging, 0, size);
        self.submit_wait(encoder)?;
        let slice = staging.slice(..);
        let (tx, rx) = mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.device
            .poll(wgpu::PollType::Wait { submission_index: None, timeout: Some(self.timeout) })
            .map_err(|e| gpu_error(format!("waiting for a map: {e}")))?;
        rx.recv_timeout(self.timeout)
            .map_err(|_| gpu_error("buffer map timed out"))?
            .map_err(|e| gpu_error(format!("buffer map failed: {e}")))?;
        let view = slice.get_mapped_range().map_err(|e| gpu_error(format!("mapped range: {e}")))?;
        let n = bytes as usize / std::mem::size_of::<T>();
        let out: Vec<T> = bytemuck::pod_collect_to_vec(&view[..n * std::mem::size_of::<T>()]);
        drop(view);
        staging.unmap();
        Ok(out)
    }
}
