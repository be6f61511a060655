//! `halflow eval`: the paper's scene flow metrics on pairs with ground truth.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use halflow::eval::{
    discover_pairs, format_report, format_table, to_json, Baseline, Camera, EvalReport, EvalSummary, GroundTruth, PairResult,
    PairSource, Protocol,
};
use halflow::eval::{moving_iou, Classes, EveryPoint, Threeway};
use halflow::refine::{refine, Label, RefineOptions};
use halflow::scan_flow::dense_flow;
use halflow::{Error, FlowOptions, Result, Sampling};

use super::common::{EngineArgs, RefineArg};
use super::outputs::check_outputs;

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
  halflow eval data/kitti-00 --baselines

Layouts: HPLFlowNet-processed folders (*/pc1.npy, */pc2.npy, flow = pc2 - pc1),
FlowNet3D-style .npz (pos1, pos2, gt or flow), `halflow simulate` output
(velodyne/*.bin + flow/*.npy), and KITTI odometry sequences (000000.bin, ...
Velodyne scans with poses.txt and calib.txt, no flow/): pairs (k, k+1) whose
ground truth is the ego-motion from the poses, right for static points only
(moving objects count as errors); the kitti protocol is their default.
Each pair is sampled with the fixed seed, run through the network, and scored
on the network's points: EPE3D (m), its median, Acc3D Strict/Relax,
Outliers3D, EPE2D (px), Acc2D, averaged per pair then over pairs (the median
is over all scored points of all pairs; the 2-D metrics over the points in
the camera's image, see --camera-calib). --baselines scores zero flow and the
mean ground-truth translation on the same points, to put the numbers in scale.")]
pub struct Args {
    #[command(flatten)]
    engine: EngineArgs,
    /// Dataset folder.
    dir: PathBuf,
    /// Which points count (default: kitti for KITTI odometry sequences, else ft3d).
    #[arg(long, value_enum)]
    protocol: Option<ProtocolArg>,
    /// KITTI calibration for the 2-D metrics: a scene flow calib_cam_to_cam.txt (P_rect_02,
    /// S_rect_02) or an odometry calib.txt (P2) (default: the FlyingThings3D camera). Only
    /// points of PC1 that project into its image count in EPE2D and Acc2D.
    #[arg(long)]
    camera_calib: Option<PathBuf>,
    /// Also write the results as JSON.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Print every pair's metrics.
    #[arg(long)]
    per_pair: bool,
    /// Also score zero flow and one constant translation (the mean ground-truth flow) on
    /// the same points.
    #[arg(long)]
    baselines: bool,
    /// Evaluate at most this many pairs.
    #[arg(long)]
    limit: Option<usize>,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// on: also score every point the protocol keeps, the whole scans through
    /// the pipeline, network-only (3-NN interpolated) and refined, with
    /// Threeway EPE (foreground dynamic / foreground static / background
    /// static; classes from a simulated sequence's labels/ and semantic/, else
    /// from the ground truth's departure from its rigid fit) and the
    /// moving-point IoU of the refinement's labels. off: the network's points only.
    #[arg(long, value_enum, default_value_t = RefineArg::On)]
    refine: RefineArg,
}

/// Scores of one pair over every protocol point: network, refined, classes, IoU.
struct EveryPointPair {
    network: PairResult,
    refined: PairResult,
    network_threeway: Threeway,
    refined_threeway: Threeway,
    iou: f64,
    labelled: bool,
}

/// The whole pair through dense flow and the refinement, scored on the protocol's points.
fn every_point(
    engine: &halflow::Engine,
    src: &PairSource,
    full: &halflow::eval::PairData,
    protocol: &Protocol,
    seed: u64,
    camera: &Camera,
) -> Result<EveryPointPair> {
    let rows = protocol.keep_indices(&full.pc1, &full.flow, full.valid.as_deref());
    let dense = dense_flow(engine, &full.pc1, &full.pc2, protocol.region(), 1, seed)?;
    let refined = refine(&full.pc1, &full.pc2, &dense.flow, None, &RefineOptions::default());
    let pick = |v: &[[f32; 3]]| rows.iter().map(|&i| v[i]).collect::<Vec<_>>();
    let (pc1, gt) = (pick(&full.pc1), pick(&full.flow));
    // Points outside the network's region have no network flow: scored as zero flow.
    let net: Vec<[f32; 3]> = pick(&dense.flow).into_iter().map(|f| if f[0].is_finite() { f } else { [0.0; 3] }).collect();
    let ours = pick(&refined.flow);
    let classes = match src {
        PairSource::Simulated { scan1, .. } => Classes::from_simulator(scan1, full.pc1.len()),
        _ => None,
    }
    .unwrap_or_else(|| Classes::from_flow(&full.pc1, &full.flow))
    .select(&rows);
    let moving: Vec<bool> = rows.iter().map(|&i| refined.labels[i] == Label::Moving).collect();
    Ok(EveryPointPair {
        network: PairResult::score(full.name.clone(), &net, &gt, &pc1, camera)?,
        refined: PairResult::score(full.name.clone(), &ours, &gt, &pc1, camera)?,
        network_threeway: Threeway::score(&net, &gt, &classes),
        refined_threeway: Threeway::score(&ours, &gt, &classes),
        iou: moving_iou(&moving, &classes.dynamic),
        labelled: classes.labelled,
    })
}

/// Every file a pair is read from (KITTI odometry sequences also read poses.txt and calib.txt).
fn pair_files(pair: &PairSource, dir: &Path) -> Vec<PathBuf> {
    match pair {
        PairSource::Hpl { pc1, pc2, .. } => vec![pc1.clone(), pc2.clone()],
        PairSource::Npz { path, .. } => vec![path.clone()],
        PairSource::Simulated { scan1, scan2, flow, .. } => vec![scan1.clone(), scan2.clone(), flow.clone()],
        PairSource::Odometry { scan1, scan2, .. } => {
            vec![scan1.clone(), scan2.clone(), dir.join("poses.txt"), dir.join("calib.txt")]
        }
    }
}

pub fn run(a: Args) -> Result<()> {
    if a.limit == Some(0) {
        return Err(Error::invalid("--limit 0: evaluates no pairs; give at least 1"));
    }
    a.engine.preset()?;
    let mut pairs = discover_pairs(&a.dir)?;
    if pairs.is_empty() {
        return Err(Error::file(&a.dir, "no scene flow pairs found (see --help for the layouts)"));
    }
    if let Some(j) = &a.json {
        let mut inputs: Vec<PathBuf> = pairs.iter().flat_map(|p| pair_files(p, &a.dir)).collect();
        inputs.extend([&a.camera_calib, &a.engine.weights].into_iter().flatten().cloned());
        check_outputs(&[j], &inputs.iter().map(PathBuf::as_path).collect::<Vec<_>>())?;
    }
    if let Some(n) = a.limit {
        pairs.truncate(n);
    }
    // Discovery returns a single layout, so the first pair tells the ground truth.
    let ground_truth = pairs[0].ground_truth();
    let default_protocol = if ground_truth == GroundTruth::EgoMotion { ProtocolArg::Kitti } else { ProtocolArg::Ft3d };
    let protocol = match a.protocol.unwrap_or(default_protocol) {
        ProtocolArg::Ft3d => Protocol::FT3D,
        ProtocolArg::Kitti => Protocol::KITTI,
        ProtocolArg::None => Protocol::NONE,
    };
    let baselines: &[Baseline] = if a.baselines { &Baseline::ALL } else { &[] };
    let camera = match &a.camera_calib {
        Some(p) => Camera::read_kitti_calib(p)?,
        None => Camera::default(),
    };
    let engine = a.engine.engine()?;
    eprintln!("{} pairs, engine on {}", pairs.len(), engine.gpu().describe());
    let bar = indicatif::ProgressBar::new(pairs.len() as u64);
    bar.set_style(indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} pairs, ETA {eta}").unwrap());
    let mut results = Vec::new();
    let mut baseline_results: Vec<Vec<PairResult>> = vec![Vec::new(); baselines.len()];
    let mut every: Vec<EveryPointPair> = Vec::new();
    for src in &pairs {
        let full = src.load()?.to_network_frame();
        let pair = protocol.apply(&full);
        if pair.pc1.len() < 3 || pair.pc2.len() < 3 {
            // suspend, not println: println prints nothing when stderr is not a terminal.
            bar.suspend(|| eprintln!("skipping {}: fewer than 3 points after the protocol", pair.name));
            bar.inc(1);
            continue;
        }
        let r =
            engine.flow(&pair.pc1, &pair.pc2, &FlowOptions { sampling: Sampling::Random { seed: a.seed }, all_levels: false })?;
        let gt: Vec<[f32; 3]> = r.pc1_rows.iter().map(|&i| pair.flow[i]).collect();
        let net = PairResult::score(pair.name.clone(), &r.flow, &gt, &r.points, &camera)?;
        let mut rows = vec![(pair.name.clone(), net.metrics)];
        for (b, out) in baselines.iter().zip(&mut baseline_results) {
            let scored = PairResult::score(pair.name.clone(), &b.predict(&gt), &gt, &r.points, &camera)?;
            rows.push((format!("{} {}", pair.name, b.label()), scored.metrics));
            out.push(scored);
        }
        if a.refine == RefineArg::On {
            let e = every_point(&engine, src, &full, &protocol, a.seed, &camera)?;
            rows.push((format!("{} every point", pair.name), e.network.metrics));
            rows.push((format!("{} refined", pair.name), e.refined.metrics));
            every.push(e);
        }
        if a.per_pair {
            bar.suspend(|| print!("{}", format_table(&rows)));
        }
        results.push(net);
        bar.inc(1);
    }
    bar.finish_and_clear();
    let report = EvalReport {
        ground_truth,
        protocol,
        network: EvalSummary::from_pairs(results),
        baselines: baselines
            .iter()
            .zip(baseline_results)
            .map(|(b, r)| (b.key(), EvalSummary::from_pairs(r)))
            .collect::<BTreeMap<_, _>>(),
        every_point: (!every.is_empty()).then(|| {
            let ious: Vec<f64> = every.iter().map(|e| e.iou).filter(|v| !v.is_nan()).collect();
            EveryPoint {
                labelled: every.iter().all(|e| e.labelled),
                network_threeway: Threeway::average(&every.iter().map(|e| e.network_threeway).collect::<Vec<_>>()),
                refined_threeway: Threeway::average(&every.iter().map(|e| e.refined_threeway).collect::<Vec<_>>()),
                moving_iou: if ious.is_empty() { f64::NAN } else { ious.iter().sum::<f64>() / ious.len() as f64 },
                network: EvalSummary::from_pairs(every.iter().map(|e| e.network.clone()).collect()),
                refined: EvalSummary::from_pairs(every.into_iter().map(|e| e.refined).collect()),
            }
        }),
    };
    print!("{}", format_report(&a.dir.display().to_string(), &report));
    if let Some(j) = &a.json {
        let text = to_json(&report)?;
        halflow::io::atomic_write(j, |w| w.write_all(text.as_bytes()))?;
        eprintln!("wrote {}", j.display());
    }
    Ok(())
}
