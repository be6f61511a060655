//! Scene flow for the shipped KITTI pair from Rust:
//! `cargo run --release --example flow_pair`.

use halflow::scan_flow::{read_velodyne_scan, Region};
use halflow::{default_weights, Engine, EngineOptions, FlowOptions};

fn main() -> halflow::Result<()> {
    let load = |f: &str| -> halflow::Result<Vec<[f32; 3]>> {
        // Network frame: x left, y up, z forward.
        let pts = read_velodyne_scan(std::path::Path::new(&format!("{}/data/kitti-00/{f}", env!("CARGO_MANIFEST_DIR"))))?;
        Ok(pts.into_iter().filter(|p| Region::LIDAR.keeps(*p)).collect()) // 0 < z < 35 m, no ground
    };
    let (pc1, pc2) = (load("000000.bin")?, load("000001.bin")?);
    let engine = Engine::new(&default_weights(), &EngineOptions::default())?;
    let out = engine.flow(&pc1, &pc2, &FlowOptions::default())?;
    let mean: f32 =
        out.flow.iter().map(|f| (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt()).sum::<f32>() / out.flow.len() as f32;
    println!("{} of {} points got flow on {}; mean |flow| {mean:.3} m", out.points.len(), pc1.len(), engine.gpu().describe());
    Ok(())
}
