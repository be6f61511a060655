//! `halflow flow`: scene flow for a pair of scans, written per PC1 row.

use std::path::{Path, PathBuf};
use std::time::Instant;

use halflow::io::{self, Frame};
use halflow::scan_flow::ground::{threshold_for, KITTI_GROUND};
use halflow::scan_flow::{dense_flow, ground_height, GROUND_Y, MAX_DEPTH};
use halflow::scan_pipeline::{GroundHeight, RegionRules};
use halflow::{Error, FlowOptions, Preset, Result, Sampling};

use halflow::refine::{refine, Label, RefineOptions, Refined};

use super::common::{check_region, EngineArgs, FrameArg, RefineArg};
use super::outputs::check_outputs;

/// `-o flow.mcap`, `--serve`: for Foxglove.
#[path = "flow_mcap.rs"]
mod flow_mcap;

#[derive(clap::Args)]
#[command(after_help = "\
Examples:
  halflow flow 000000.bin 000001.bin -o flow.npy --viz flow.png
  halflow flow a.pcd b.pcd --frame velodyne -o flow.ply
  halflow flow pc1.npy pc2.npy --frame net --as-given --no-region --sampled -o out.npy
  halflow flow a.bin b.bin --weights halflow.safetensors --preset kitti --passes 4
  halflow flow drive.bag --topic /velodyne_points --pair 10 11 -o flow.npy
  halflow flow drive.bag --topic /velodyne_points -o flow.mcap --serve
  halflow flow seq/velodyne -o flow.mcap

Output (by the extension of -o): .npy is an (N, 3) float32 array with one row
per row of PC1, in PC1's frame: rows the network sampled get its flow, other
kept rows get flow interpolated from the network's points (3 nearest,
inverse squared distance), rows outside the region get NaN. .bin holds the
same rows as raw float32. .ply holds PC1 + flow, coloured by flow magnitude
(--ply-layers adds PC1 in blue and PC2 in green). With --sampled only the
network's own points are written: .npy/.bin rows are x, y, z, fx, fy, fz.

Default weights: built in, trained on `halflow simulate` data (LiDAR streets
and flying objects); their measured accuracy is in weights/README.md. The
authors' released checkpoint (trained on FlyingThings3D) converts with
`halflow convert` and runs with --weights.

A recording (ROS 1 .bag; ROS 2 bag folder, or its .db3 or .mcap file; a
plain .mcap) as PC1 with --topic T --pair I J: messages I and J (0-based)
of T's sensor_msgs/PointCloud2 messages, in the frame of the sensor
(velodyne by default); the output has one row per point of message I
(height x width, invalid points get NaN). Without --topic the error lists
the topics.

Large coordinates: inputs are read at their own precision (float64 for LAS,
double PLY/PCD fields, float64 .npy). When a coordinate of either cloud is
beyond 1e4 m (georeferenced data: UTM northings are ~5e6 m, where float32
has a 0.5 m step), both clouds are moved to PC1's float64 centroid before
they become float32, and the shift is added back to the points written to
.ply and --sampled outputs (float32 files: positions there keep float32's
precision at that magnitude). Flow vectors do not depend on the shift. The
region filters (--max-depth, ground) then apply around that centroid: use
--no-region for such data. Coordinates beyond 1e14 m are refused (float32
distances would overflow).")]
pub struct Args {
    #[command(flatten)]
    engine: EngineArgs,
    /// First cloud (.bin KITTI Velodyne, .npy, .npz, .ply, .pcd, .las, .laz), or a recording (with --topic, --pair).
    pc1: PathBuf,
    /// Second cloud (same formats).
    pc2: Option<PathBuf>,
    #[command(flatten)]
    recording: super::recording_args::FlowRecordingArgs,
    #[command(flatten)]
    foxglove: flow_mcap::FoxgloveArgs,
    /// Output file: .npy, .bin or .ply; or .mcap, for Foxglove: every consecutive
    /// pair of a recording's topic or of a folder's scans (PC1 a folder), or one pair.
    #[arg(short, long, default_value = "flow.npy")]
    output: PathBuf,
    /// Seed of the random sampling (same seed, same output).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Frame of the inputs: velodyne (x forward, y left, z up) or net (x left, y up, z forward);
    /// default: velodyne for .bin, net otherwise.
    #[arg(long, value_enum)]
    frame: Option<FrameArg>,
    /// Feed the clouds exactly as given (each must have N points; the first N/4 are the layer-0 centres).
    #[arg(long)]
    as_given: bool,
    /// Network passes over disjoint random samples (more rows get the network's own flow).
    #[arg(long, default_value_t = 1)]
    passes: usize,
    /// Keep points with depth (net z) below this (metres).
    #[arg(long, default_value_t = MAX_DEPTH as f32)]
    max_depth: f32,
    /// Keep points behind the sensor too (default: only depth > 0, as the paper).
    #[arg(long)]
    keep_behind: bool,
    /// Ground removal for LiDAR (Velodyne-frame) input: drop points lower than this
    /// (net y, metres; the sensor is at 0; default -1.35, KITTI's: its sensor is
    /// 1.73 m up), or `auto`: 0.38 m above the ground found in PC1 (the most
    /// populated height band 0.2-4 m below the sensor, 3-25 m away). A note says
    /// when the default does not fit the scan. Network-frame input keeps its ground.
    #[arg(long, allow_hyphen_values = true, value_parser = parse_ground)]
    ground_height: Option<GroundArg>,
    /// Keep ground points.
    #[arg(long)]
    keep_ground: bool,
    /// Keep points within this horizontal radius (metres).
    #[arg(long)]
    max_radius: Option<f32>,
    /// Use every point (no depth, ground or radius filter).
    #[arg(long)]
    no_region: bool,
    /// Write only the network's own points with their flow.
    #[arg(long)]
    sampled: bool,
    /// Bird's-eye picture (PNG): PC1 blue, PC2 green, PC1 + flow red.
    #[arg(long)]
    viz: Option<PathBuf>,
    /// With a .ply output, also write PC1 (blue) and PC2 (green) as layers.
    #[arg(long)]
    ply_layers: bool,
    /// Refine the network's flow with the scans' geometry: the ego-motion by
    /// registering the whole scans, moving objects as rigid clusters, and flow
    /// for every finite point (ground and far points included). Writes the
    /// labels (OUTPUT stem + .labels.npy, u8: 0 static, 1 moving, 2 unknown)
    /// and a JSON sidecar (stem + .json: ego-motion, objects, notes). off: the
    /// network's flow alone, NaN outside the region. --as-given and --sampled
    /// are always the network's.
    #[arg(long, value_enum, default_value_t = RefineArg::On)]
    refine: RefineArg,
}

/// `OUTPUT` with its extension replaced by `suffix` (`flow.npy` → `flow.labels.npy`).
fn sidecar(output: &Path, suffix: &str) -> PathBuf {
    let stem = output.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    output.with_file_name(format!("{stem}.{suffix}"))
}

/// A cloud's finite points and, when some were dropped, the file row of each
/// (so the output keeps one row per row of the file).
struct Points {
    points: Vec<[f32; 3]>,
    file_rows: usize,
    rows: Option<Vec<usize>>,
}

fn finite_points(path: &Path, cloud: io::Cloud) -> Result<Points> {
    let file_rows = cloud.len();
    let Some(rows) = io::finite_rows(&cloud.points) else {
        return Ok(Points { points: cloud.points, file_rows, rows: None });
    };
    if rows.is_empty() {
        return Err(Error::file(path, format!("all {file_rows} points have non-finite (NaN or infinite) coordinates")));
    }
    eprintln!(
        "warning: {}: dropped {} of {file_rows} points with non-finite coordinates",
        path.display(),
        file_rows - rows.len()
    );
    let points = rows.iter().map(|&i| cloud.points[i]).collect();
    Ok(Points { points, file_rows, rows: Some(rows) })
}

/// `--ground-height`: a height in metres or `auto`.
#[derive(Clone, Copy, Debug)]
enum GroundArg {
    Auto,
    At(f32),
}

fn parse_ground(s: &str) -> std::result::Result<GroundArg, String> {
    if s == "auto" {
        return Ok(GroundArg::Auto);
    }
    match s.parse::<f32>() {
        Ok(h) if h.is_finite() => Ok(GroundArg::At(h)),
        _ => Err(format!("{s:?}: expected a height in metres (e.g. -1.35) or auto")),
    }
}

/// `--ground-height` as the region's rule (KITTI's by default).
fn ground_rule(arg: Option<GroundArg>) -> GroundHeight {
    match arg {
        Some(GroundArg::Auto) => GroundHeight::Auto,
        Some(GroundArg::At(h)) => GroundHeight::At(h),
        None => RegionRules::default().ground_height,
    }
}

/// What the ground rule does to PC1 (network frame), on stderr: where
/// `auto` found the ground, or a note when KITTI's default does not fit it.
fn tell_ground(name: &Path, pc1: &[[f32; 3]], arg: Option<GroundArg>) {
    let kitti = GROUND_Y as f32;
    match (arg, ground_height(pc1)) {
        (Some(GroundArg::Auto), Some(g)) => {
            eprintln!("ground of {} at {g:.2} m: dropping points below {:.2} m", name.display(), threshold_for(g));
        }
        (None, Some(g)) if (threshold_for(g) - kitti).abs() > 0.3 => {
            let what = if threshold_for(g) > kitti {
                "keeps the ground".to_string()
            } else {
                format!("also drops what stands up to {:.2} m on it", kitti - g)
            };
            eprintln!(
                "note: {}: the ground is {:.2} m below the sensor (KITTI's: {:.2}), so the default --ground-height \
                 {kitti} {what}; --ground-height auto drops below {:.2} m",
                name.display(),
                -g,
                -KITTI_GROUND,
                threshold_for(g)
            );
        }
        _ => {}
    }
}

/// The bird's-eye picture is always PNG.
fn check_extension(path: &Path, allowed: &[&str]) -> Result<()> {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    if allowed.contains(&ext.as_str()) {
        return Ok(());
    }
    let list: Vec<String> = allowed.iter().map(|e| format!(".{e}")).collect();
    Err(Error::file(path, format!("unknown output extension {ext:?} (supported: {})", list.join(", "))))
}

pub fn run(a: Args) -> Result<()> {
    if flow_mcap::wanted(&a) {
        return flow_mcap::run(a);
    }
    io::output_format(&a.output)?;
    if let Some(v) = &a.viz {
        check_extension(v, &["png"])?;
    }
    let refining = a.refine == RefineArg::On && !a.as_given && !a.sampled;
    let (labels_path, json_path) = (sidecar(&a.output, "labels.npy"), sidecar(&a.output, "json"));
    let sidecars: Vec<&Path> = if refining { vec![labels_path.as_path(), json_path.as_path()] } else { vec![] };
    let outputs: Vec<&Path> =
        std::iter::once(a.output.as_path()).chain(a.viz.as_deref()).chain(sidecars.iter().copied()).collect();
    let inputs: Vec<&Path> =
        std::iter::once(a.pc1.as_path()).chain(a.pc2.as_deref()).chain(a.engine.weights.as_deref()).collect();
    check_outputs(&outputs, &inputs)?;
    let preset: Preset = a.engine.preset()?;
    let ([in1, in2], origin) = super::recording_args::flow_inputs(&a.pc1, a.pc2.as_deref(), &a.recording)?;
    let (frame1, frame2) =
        (a.frame.map(Frame::from).unwrap_or(in1.default_frame), a.frame.map(Frame::from).unwrap_or(in2.default_frame));
    let (name1, name2) = (in1.name, in2.name);
    if origin != [0.0; 3] {
        eprintln!(
            "note: coordinates beyond {} m: both clouds moved to PC1's centroid ({:.3}, {:.3}, {:.3}) before float32",
            io::LOCAL_ORIGIN_BEYOND,
            origin[0],
            origin[1],
            origin[2]
        );
    }
    let input1 = finite_points(&name1, in1.cloud)?;
    let (mut pc1, file_rows1, rows1) = (input1.points, input1.file_rows, input1.rows);
    let mut pc2 = finite_points(&name2, in2.cloud)?.points;
    frame1.convert_all(Frame::Net, &mut pc1);
    frame2.convert_all(Frame::Net, &mut pc2);

    let rules = RegionRules {
        max_depth: a.max_depth,
        keep_behind: a.keep_behind,
        ground_height: ground_rule(a.ground_height),
        keep_ground: a.keep_ground,
        max_radius: a.max_radius,
        everything: a.no_region || a.as_given,
    };
    // Where the region removes ground (LiDAR input), PC1 decides an automatic threshold.
    if rules.removes_ground(frame1) {
        tell_ground(&name1, &pc1, a.ground_height);
    }
    let region = rules.region(frame1, &pc1).map_err(|why| Error::file(&name1, why))?;
    if !(a.no_region || a.as_given) {
        const HINTS: &str = "--frame, --keep-behind, --keep-ground, --max-depth or --no-region";
        check_region(&name1, &pc1, frame1, region, HINTS)?;
        check_region(&name2, &pc2, frame2, region, HINTS)?;
    }
    let t = Instant::now();
    let engine = a.engine.engine()?;
    eprintln!("engine on {} ready in {:.2?}", engine.gpu().describe(), t.elapsed());
    let t = Instant::now();
    let mut refined: Option<Refined> = None;
    let (mut flow, passes) = if a.as_given {
        let r = engine.flow(&pc1, &pc2, &FlowOptions { sampling: Sampling::AsGiven, all_levels: false })?;
        let mut flow = vec![[f32::NAN; 3]; pc1.len()];
        for (k, &row) in r.pc1_rows.iter().enumerate() {
            flow[row] = r.flow[k];
        }
        eprintln!("as given: {} of {} PC1 rows are layer-0 centres", r.pc1_rows.len(), pc1.len());
        (flow, vec![r])
    } else {
        let d = dense_flow(&engine, &pc1, &pc2, region, a.passes, a.seed)?;
        eprintln!(
            "kept {} of {} PC1 points ({} from the network in {} pass(es), {} interpolated); {:.2?}",
            d.kept,
            file_rows1,
            d.from_network,
            d.passes.len(),
            d.interpolated,
            t.elapsed()
        );
        let kept2 = pc2.iter().filter(|p| region.keeps(**p)).count();
        for (name, kept) in [(&name1, d.kept), (&name2, kept2)] {
            if kept < preset.n {
                eprintln!(
                    "warning: {}: {kept} points in the region < {} network points: the sample repeats points (shortfall rule)",
                    name.display(),
                    preset.n
                );
            }
        }
        if refining {
            let t = Instant::now();
            let r = refine(&pc1, &pc2, &d.flow, None, &RefineOptions::default());
            tell_refined(&r, t.elapsed());
            refined = Some(r);
            (refined.as_ref().unwrap().flow.clone(), d.passes)
        } else {
            (d.flow, d.passes)
        }
    };

    if let Some(png) = &a.viz {
        // Refined flow covers every point: show them all; the network's only its region.
        let pc2_shown: Vec<[f32; 3]> = pc2.iter().copied().filter(|p| refined.is_some() || region.keeps(*p)).collect();
        let moving: Option<Vec<bool>> = refined.as_ref().map(|r| r.labels.iter().map(|l| *l == Label::Moving).collect());
        super::common::write_viz(png, &pc1, &pc2_shown, &flow, moving.as_deref())?;
        eprintln!("wrote {}", png.display());
    }
    // Labels per file row (non-finite rows unknown) and the sidecar, in PC1's frame.
    let finite_labels: Option<Vec<u8>> = refined.as_ref().map(Refined::label_bytes);
    if let (Some(r), Some(l)) = (refined.take(), &finite_labels) {
        let file_labels = match &rows1 {
            Some(rows) => halflow::scan_pipeline::expand_rows(rows, l, file_rows1, Label::Unknown as u8),
            None => l.clone(),
        };
        halflow::sim::output::write_npy_1d(&labels_path, &file_labels)?;
        let json = serde_json::to_string_pretty(&r.in_frame(frame1).summary_json()).map_err(|e| Error::invalid(e.to_string()))?;
        let written = halflow::sim::output::write_atomic(&json_path, |w| w.write_all(json.as_bytes()));
        write_or_undo(written, &[labels_path.as_path()])?;
    }

    // Back to the input's frame (a rotation: points and vectors alike).
    Frame::Net.convert_all(frame1, &mut flow);
    if a.sampled {
        let mut rows: Vec<[f32; 6]> = Vec::new();
        for r in &passes {
            // PC1's own coordinates of the sampled rows (the engine's are re-centred, off by round-off).
            for (&row, f) in r.pc1_rows.iter().zip(&r.flow) {
                let (p, f) = (unshift(Frame::Net.convert(frame1, pc1[row]), origin), Frame::Net.convert(frame1, *f));
                rows.push([p[0], p[1], p[2], f[0], f[1], f[2]]);
            }
        }
        super::common::write_sampled(&a.output, &rows)?;
    } else if !a.output.extension().is_some_and(|e| e.eq_ignore_ascii_case("ply")) && rows1.is_some() {
        // Rows dropped as non-finite get NaN flow, so row i is still the file's row i.
        let mut full = vec![[f32::NAN; 3]; file_rows1];
        for (&row, f) in rows1.as_ref().unwrap().iter().zip(&flow) {
            full[row] = *f;
        }
        write_or_undo(super::common::write_flow(&a.output, &[], &[], &full, None, false), &sidecars)?;
    } else {
        let mut pc1_in = pc1.clone();
        Frame::Net.convert_all(frame1, &mut pc1_in);
        let mut pc2_in = pc2.clone();
        Frame::Net.convert_all(frame2, &mut pc2_in);
        for p in pc1_in.iter_mut().chain(pc2_in.iter_mut()) {
            *p = unshift(*p, origin);
        }
        let written = super::common::write_flow(&a.output, &pc1_in, &pc2_in, &flow, finite_labels.as_deref(), a.ply_layers);
        write_or_undo(written, &sidecars)?;
    }
    eprintln!("wrote {}", a.output.display());
    for s in &sidecars {
        eprintln!("wrote {}", s.display());
    }
    Ok(())
}

/// A failed output takes the ones written before it along (no partial output).
fn write_or_undo(written: Result<()>, sidecars: &[&Path]) -> Result<()> {
    if written.is_err() {
        for s in sidecars {
            let _ = std::fs::remove_file(s);
        }
    }
    written
}

/// One line on what the refinement found, and its notes.
fn tell_refined(r: &Refined, took: std::time::Duration) {
    let t = &r.ego.transform;
    let [s, m, u] = r.label_counts();
    eprintln!(
        "refined in {took:.2?}: ego-motion {:.3} m, {:.2} deg ({:?}, {:.0} % overlap); {} moving object(s); \
         {s} static, {m} moving, {u} unknown points",
        t.translation_norm(),
        t.rotation_angle().to_degrees(),
        r.ego.source,
        100.0 * r.ego.overlap,
        r.objects.len()
    );
    for n in &r.notes {
        eprintln!("note: {n}");
    }
}

/// A point of the local frame back in the file's coordinates (the output formats are float32).
fn unshift(p: [f32; 3], origin: [f64; 3]) -> [f32; 3] {
    [0, 1, 2].map(|k| (p[k] as f64 + origin[k]) as f32)
}
