//! `halflow eval`: the paper's scene flow metrics on pairs with ground truth.

use std::path::PathBuf;

use halflow::eval::{discover_pairs, flow_metrics, format_summary, format_table, to_json, Camera, EvalSummary, PairResult, Protocol};
use halflow::{Error, FlowOptions, Result, Sampling};

use super::common::{check_writable, EngineArgs};

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum ProtocolArg {
    /// Depth < 35 m (FlyingThings3D).
    Ft3d,
    /// Depth < 35 m and ground removal (net y < -1.35 m) (KITTI).
    Kitti,
    /// Every point.
    None,
}

#[derive(clap::Args)]
#[command(after_help = "\
Examples:
  halflow eval data/FlyingThings3D_subset_processed_35m/val --protocol ft3d
  halflow eval data/KITTI_processed_occ_final --protocol kitti --json kitti.json
  halflow eval sim_flying --weights halflow.safetensors

Layouts: HPLFlowNet-processed folders (*/pc1.npy, */pc2.npy, flow = pc2 - pc1),
FlowNet3D-style .npz (pos1, pos2, gt or flow), and `halflow simulate` output
(velodyne/*.bin + flow/*.npy). Each pair is sampled with the fixed seed, run
through the network, and scored on the network's points: EPE3D (m), Acc3D
Strict/Relax, Outliers3D, EPE2D (px), Acc2D, averaged per pair then over pairs.")]
pub struct Args {
    #[command(flatten)]
    engine: EngineArgs,
    /// Dataset folder.
    dir: PathBuf,
    #[arg(long, value_enum, default_value = "ft3d")]
    protocol: ProtocolArg,
    /// KITTI calib file with P_rect_02 for the 2-D metrics (default: FlyingThings3D camera).
    #[arg(long)]
    camera_calib: Option<PathBuf>,
    /// Also write the results as JSON.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Print every pair's metrics.
    #[arg(long)]
    per_pair: bool,
    /// Evaluate at most this many pairs.
    #[arg(long)]
    limit: Option<usize>,
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

pub fn run(a: Args) -> Result<()> {
    if let Some(j) = &a.json {
        check_writable(j)?;
    }
    let mut pairs = discover_pairs(&a.dir)?;
    if pairs.is_empty() {
        return Err(Error::file(&a.dir, "no scene flow pairs found (see --help for the layouts)"));
    }
    if let Some(n) = a.limit {
        pairs.truncate(n);
    }
    let protocol = match a.protocol {
        ProtocolArg::Ft3d => Protocol::FT3D,
        ProtocolArg::Kitti => Protocol::KITTI,
        ProtocolArg::None => Protocol::NONE,
    };
    let camera = match &a.camera_calib {
        Some(p) => Camera::from_kitti_calib(&std::fs::read_to_string(p).map_err(|e| Error::io(p, e))?)
            .map_err(|e| Error::file(p, e.to_string()))?,
        None => Camera::default(),
    };
    let engine = a.engine.engine()?;
    eprintln!("{} pairs, engine on {}", pairs.len(), engine.gpu().describe());
    let bar = indicatif::ProgressBar::new(pairs.len() as u64);
    bar.set_style(indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} pairs, ETA {eta}").unwrap());
    let mut results = Vec::new();
    for src in &pairs {
        let pair = protocol.apply(&src.load()?.to_network_frame());
        if pair.pc1.len() < 3 || pair.pc2.len() < 3 {
            bar.println(format!("skipping {}: fewer than 3 points after the protocol", pair.name));
            bar.inc(1);
            continue;
        }
        let r = engine.flow(&pair.pc1, &pair.pc2, &FlowOptions { sampling: Sampling::Random { seed: a.seed }, all_levels: false })?;
        let gt: Vec<[f32; 3]> = r.pc1_rows.iter().map(|&i| pair.flow[i]).collect();
        let metrics = flow_metrics(&r.flow, &gt, &r.points, &camera)?;
        if a.per_pair {
            bar.println(format_table(&[(pair.name.clone(), metrics)]));
        }
        results.push(PairResult { name: pair.name, metrics });
        bar.inc(1);
    }
    bar.finish_and_clear();
    let summary = EvalSummary::from_pairs(results);
    print!("{}", format_summary(&a.dir.display().to_string(), &summary));
    if let Some(j) = &a.json {
        let text = to_json(&summary)?;
        halflow::io::atomic_write(j, |w| w.write_all(text.as_bytes()))?;
        eprintln!("wrote {}", j.display());
    }
    Ok(())
}
