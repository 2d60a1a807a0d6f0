//! wgpu smoke test: logs the adapter, runs one compute dispatch (a small render) and checks it
//! against the CPU path. Skips with a message when there is no adapter, unless
//! GILO_REQUIRE_GPU=1, which makes it fail.

mod common;

use gilo_core::Mixture;
use gilo_raster::gpu::{self, Availability};
use gilo_raster::{Backend, RenderOptions, render_mixture};

#[test]
fn adapter_dispatch_matches_cpu() {
    if !common::gpu_or_skip("gpu_smoke") {
        return;
    }
    let Availability::Ready(ctx) = gpu::context() else { unreachable!("checked above") };
    let info = &ctx.info;
    eprintln!(
        "adapter: {} | backend {:?} | type {:?} | driver {} {} | max storage binding {} MiB | max workgroups/dim {}",
        info.name,
        info.backend,
        info.device_type,
        info.driver,
        info.driver_info,
        ctx.limits.max_storage_buffer_binding_size >> 20,
        ctx.limits.max_compute_workgroups_per_dimension
    );
    let mut m = Mixture::new(2, 1).unwrap();
    m.push(&[1.0], &[0.5, 0.5], &[0.02, 0.005, 0.005, 0.01]).unwrap();
    let mut o = RenderOptions::new(32, 32, [0.0, 0.0, 1.0, 1.0]);
    o.backend = Backend::Gpu;
    let g = render_mixture(&m, &o).unwrap();
    o.backend = Backend::Cpu;
    let c = render_mixture(&m, &o).unwrap();
    let diff = g.max_abs_diff(&c).unwrap();
    eprintln!("one-lobe 32² render: max |GPU − CPU| = {diff:.3e} (max value {:.3e})", c.max_abs());
    assert!(g.max_abs() > 0.0);
    assert!(diff <= 1e-5 * c.max_abs());
}
