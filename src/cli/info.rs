//! `halflow info`: adapters, the one chosen, and the limits the kernels need.

use halflow::gpu::{list_adapters, Gpu, GpuOptions};

#[derive(clap::Args)]
#[command(after_help = "Examples:\n  halflow info\n  halflow info --adapter llvmpipe\n  HALFLOW_ADAPTER=nvidia halflow info")]
pub struct Args {
    /// Pick the adapter whose name contains this (case-insensitive); default: HALFLOW_ADAPTER, else the best one.
    #[arg(long)]
    adapter: Option<String>,
}

pub fn run(args: Args) -> halflow::Result<()> {
    let adapters = list_adapters();
    println!("adapters ({}):", adapters.len());
    for a in &adapters {
        println!("  {} [{}; {}; driver {}]", a.name, a.backend, a.device_type, a.driver);
    }
    let gpu = Gpu::new(&GpuOptions { adapter: args.adapter, ..Default::default() })?;
    println!("chosen: {}", gpu.describe());
    let l = &gpu.limits;
    println!("limits requested:");
    println!("  storage buffers per stage   {}", l.max_storage_buffers_per_shader_stage);
    println!("  storage binding size        {} MiB", l.max_storage_buffer_binding_size >> 20);
    println!("  max buffer size             {} MiB", l.max_buffer_size >> 20);
    println!("  workgroup storage           {} KiB", l.max_compute_workgroup_storage_size >> 10);
    println!("  invocations per workgroup   {}", l.max_compute_invocations_per_workgroup);
    println!("  workgroups per dimension    {}", l.max_compute_workgroups_per_dimension);
    println!("  timestamp queries           {}", if gpu.has_timestamps() { "yes" } else { "no" });
    match gpu.subgroup_size {
        Some(n) => println!("  subgroups                   {n} invocations (subgroup kernels where written for {n})"),
        None => println!("  subgroups                   off (portable kernels)"),
    }
    Ok(())
}
