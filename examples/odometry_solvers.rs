//! Plain vs robust (Cauchy) rigid fits on a simulated sequence's ground-truth
//! flow, moving objects included, with the noise of a network's output:
//! `cargo run --release --example odometry_solvers -- SIM_DIR [NOISE_M]`
//! (SIM_DIR from `halflow simulate`). Each pair: 8192 random points of frame
//! k (as one network pass gives), flow = ground truth + Gaussian noise.

use std::path::Path;

use halflow::io::read_cloud;
use halflow::odometry::{self, Rigid, Solver};
use halflow::rng::SplitMix64;

fn main() -> halflow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let dir = Path::new(args.get(1).map(String::as_str).unwrap_or("sim"));
    let noise: f64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(0.05);
    let gt: Vec<Rigid> = odometry::read_rigid_poses(&dir.join("poses.txt"))?;
    let frames = gt.len();
    let mut rng = SplitMix64::new(7);
    let mut gauss = move || {
        let (u, v) = (rng.next_f64().max(1e-300), rng.next_f64());
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    };
    let solvers = [("plain", Solver::Plain), ("cauchy", Solver::cauchy_default())];
    let mut incs: Vec<Vec<Rigid>> = vec![Vec::new(); solvers.len()];
    for k in 0..frames - 1 {
        let pts = read_cloud(&dir.join(format!("velodyne/{k:06}.bin")))?.points;
        let bytes = std::fs::read(dir.join(format!("flow/{k:06}.npy"))).map_err(|e| halflow::Error::io(dir, e))?;
        let flow: Vec<f32> = npyz::NpyFile::new(&bytes[..])
            .map_err(|e| halflow::Error::invalid(e.to_string()))?
            .into_vec()
            .map_err(|e| halflow::Error::invalid(e.to_string()))?;
        let mut r = SplitMix64::new(k as u64);
        let rows: Vec<usize> = halflow::prepare::sample_indices(pts.len(), 8192, &mut r);
        let p: Vec<[f32; 3]> = rows.iter().map(|&i| pts[i]).collect();
        let f: Vec<[f32; 3]> = rows.iter().map(|&i| [0, 1, 2].map(|d| flow[i * 3 + d] + (noise * gauss()) as f32)).collect();
        for (s, (_, solver)) in solvers.iter().enumerate() {
            incs[s].push(odometry::increment_from_flow(&p, &f, None, *solver)?);
        }
    }
    for (s, (name, _)) in solvers.iter().enumerate() {
        let est = odometry::chain_increments(&incs[s]);
        let m = odometry::kitti_or_short_metric(&gt, &est)?;
        println!("{name:>6}: {}", m.summary());
    }
    Ok(())
}
