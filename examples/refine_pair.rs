//! The refinement on the shipped KITTI frames, step by step, scored against
//! the scans' own motion (`data/kitti-00/poses-scans.txt`):
//! `cargo run --release --example refine_pair [-- FIRST]` (frames FIRST, FIRST + 1).

use halflow::eval::ego_motion::{rigid_flow, static_point_motion};
use halflow::odometry::{read_rigid_poses, Rigid};
use halflow::refine::{refine, RefineOptions};
use halflow::scan_flow::{dense_flow, read_velodyne_scan, Region};
use halflow::{default_weights, Engine, EngineOptions};

fn median(mut v: Vec<f32>) -> f32 {
    v.sort_by(f32::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f32::NAN)
}

fn errors(flow: &[[f32; 3]], truth: &[[f32; 3]], keep: impl Fn(usize) -> bool) -> Vec<f32> {
    (0..flow.len())
        .filter(|&i| keep(i) && flow[i].iter().all(|v| v.is_finite()))
        .map(|i| (0..3).map(|k| (flow[i][k] - truth[i][k]).powi(2)).sum::<f32>().sqrt())
        .collect()
}

fn main() -> halflow::Result<()> {
    let first: usize = std::env::args().nth(1).map_or(0, |a| a.parse().expect("a frame number"));
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data/kitti-00");
    let scan = |k: usize| read_velodyne_scan(&dir.join(format!("{k:06}.bin")));
    let (pc1, pc2) = (scan(first)?, scan(first + 1)?);
    let engine = Engine::new(&default_weights(), &EngineOptions::default())?;
    let net = dense_flow(&engine, &pc1, &pc2, Region::LIDAR, 1, 0)?.flow;
    let out = refine(&pc1, &pc2, &net, None, &RefineOptions::default());

    let poses = read_rigid_poses(&dir.join("poses-scans.txt"))?;
    let tr = Rigid::from_matrix(&halflow::io::poses::read_calib_tr(&dir.join("calib.txt"))?);
    // The truth in the Velodyne frame, taken to the network frame (the inverse axis change).
    let velo = static_point_motion(&tr, &poses[first], &poses[first + 1]);
    let m = Rigid::new([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]], [0.0; 3]);
    let truth_motion = velo.conjugate(&m);
    let truth = rigid_flow(&pc1, &truth_motion);
    let in_region = |i: usize| Region::LIDAR.keeps(pc1[i]);
    println!("pair {first}-{}: {} points", first + 1, pc1.len());
    println!(
        "network in region: median EPE {:.4} m ({} points)",
        median(errors(&net, &truth, in_region)),
        errors(&net, &truth, in_region).len()
    );
    if let Some(f) = out.network_fit {
        println!("network rigid fit: median EPE {:.4} m", median(errors(&rigid_flow(&pc1, &f), &truth, |_| true)));
    }
    println!(
        "refined: median EPE {:.4} m in region, {:.4} m all {} points; ego {:?} overlap {:.2} residual {:.3} degenerate {}",
        median(errors(&out.flow, &truth, in_region)),
        median(errors(&out.flow, &truth, |_| true)),
        errors(&out.flow, &truth, |_| true).len(),
        out.ego.source,
        out.ego.overlap,
        out.ego.residual,
        out.ego.degenerate
    );
    let ego_err = errors(&rigid_flow(&pc1, &out.ego.transform), &truth, |_| true);
    println!(
        "ego-motion alone: median EPE {:.4} m, mean {:.4}",
        median(ego_err.clone()),
        ego_err.iter().sum::<f32>() / ego_err.len() as f32
    );
    println!(
        "labels static/moving/unknown {:?}; {} objects; network departs from the ego-motion on {:.1} % of its points",
        out.label_counts(),
        out.objects.len(),
        100.0 * out.disagreement
    );
    for o in &out.objects {
        println!(
            "  object at {:?}: {} points, residual {:.3} (static {:.3})",
            o.centroid,
            o.rows.len(),
            o.residual,
            o.static_residual
        );
    }
    for (name, t) in &out.timings {
        println!("  {name}: {t:.2?}");
    }
    for n in &out.notes {
        println!("note: {n}");
    }
    Ok(())
}
