//! Device faults come back as one-line errors, not panics (the hostile-input
//! audit's device part): no adapter, a binding over the device's limit, a
//! buffer over the device's size limit, a validation error at bind time, a
//! lost device, a timeout.

use std::time::Duration;

use halflow::gpu::{Gpu, GpuOptions};
use halflow::kernels::elementwise::add;
use halflow::kernels::fps::{fps, FpsShape};

use crate::{gpu, random_f32};

fn assert_one_line(err: &halflow::Error, needle: &str) {
    let msg = err.to_string();
    assert!(!msg.contains('\n'), "more than one line: {msg:?}");
    assert!(msg.contains(needle), "{msg:?} does not say {needle:?}");
}

#[test]
fn an_adapter_that_does_not_exist_is_a_one_line_error() {
    let opts = GpuOptions { adapter: Some("nonexistent-adapter-xyz".into()), ..Default::default() };
    let err = Gpu::new(&opts).err().expect("no adapter has that name");
    assert_one_line(&err, "no adapter name contains \"nonexistent-adapter-xyz\"");
}

#[test]
fn the_kernels_fit_webgpu_default_storage_buffers() {
    assert_eq!(halflow::kernels::STORAGE_BUFFERS, 7, "the widest kernel (pair_linear) binds 7");
    const { assert!(halflow::kernels::STORAGE_BUFFERS <= halflow::gpu::WEBGPU_STORAGE_BUFFERS) };
    assert!(gpu().limits.max_storage_buffers_per_shader_stage >= halflow::kernels::STORAGE_BUFFERS);
}

#[test]
fn a_binding_over_the_device_limit_is_refused_before_wgpu_sees_it() {
    let opts = GpuOptions { max_storage_binding: Some(1 << 20), ..Default::default() };
    let small = Gpu::new(&opts).unwrap();
    assert_eq!(small.limits.max_storage_buffer_binding_size, 1 << 20);
    let n = 300_000; // 1.2 MB per buffer
    let a = small.upload("a", &random_f32(1, n, -1.0, 1.0));
    let err = add(&small, &a, &a, &a, n as u32).err().expect("a 1.2 MB binding on a 1 MiB device");
    assert_one_line(&err, "storage binding limit");
    // The whole network on that device: the first oversized layer is named, nothing panics.
    let err = halflow::Engine::with_gpu(small, &halflow::default_weights(), halflow::Preset::FT3D).err().unwrap();
    assert_one_line(&err, "storage binding limit");
}

#[test]
fn a_buffer_over_the_device_size_limit_is_an_error() {
    let g = gpu();
    let err = g.try_storage("huge", g.limits.max_buffer_size + 4).expect_err("over max_buffer_size");
    assert_one_line(&err, "huge");
}

#[test]
fn a_validation_error_at_bind_time_is_an_error() {
    let g = gpu();
    // A buffer without STORAGE usage: wgpu's validation fails inside the launch's error scope.
    let mappable = g.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("mappable"),
        size: 64,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let ok = g.upload("ok", &[0f32; 16]);
    let err = add(g, &ok, &mappable, &ok, 16).err().expect("a non-storage buffer cannot be bound");
    assert_one_line(&err, "add");
    g.check_fault().expect("the error was caught by the scope, not left for the device");
}

#[test]
fn a_lost_device_fails_the_next_run() {
    let lost = Gpu::new(&GpuOptions::default()).unwrap();
    let (a, out) = (lost.upload("a", &[1f32; 64]), lost.storage("out", 256));
    let step = add(&lost, &a, &a, &out, 64).unwrap();
    lost.device.destroy();
    let err = lost.run(&[&step]).expect_err("a destroyed device cannot run");
    assert_one_line(&err, "");
    assert!(lost.read::<f32>(&out, 64).is_err());
}

#[test]
fn a_run_past_the_timeout_is_an_error() {
    let opts = GpuOptions { timeout: Duration::ZERO, ..Default::default() };
    let hurried = Gpu::new(&opts).unwrap();
    let n = 8192;
    let xyz = hurried.upload("xyz", &random_f32(2, 64 * n * 3, -10.0, 10.0));
    let idx = hurried.storage("idx", 64 * 2048 * 4);
    // 64 clouds of 8192 points to 2048 each: far longer than no time at all.
    let steps = fps(&hurried, FpsShape { batch: 64, n: n as u32, m: 2048 }, &xyz, &idx).unwrap();
    let err = hurried.run(&steps.iter().collect::<Vec<_>>()).expect_err("no time allowed");
    assert_one_line(&err, "timeout");
}
