//! Print-ready results: a fixed-width table in the paper's column order and JSON.

use std::collections::BTreeMap;

use serde::Serialize;

use super::{Baseline, EvalSummary, FlowMetrics, GroundTruth, Protocol, Threeway};
use crate::Result;

const HEADER: [&str; 8] = ["EPE3D(m)", "medEPE3D", "Acc3DS", "Acc3DR", "Outliers3D", "EPE2D(px)", "Acc2D", "points"];

fn cell(v: f64) -> String {
    if v.is_nan() {
        "-".to_string()
    } else {
        format!("{v:.4}")
    }
}

/// A fixed-width table, one row per (label, metrics), columns as in the paper's Table
/// (EPE3D, Acc3D Strict, Acc3D Relax, Outliers3D, EPE2D, Acc2D; shares as fractions, 4
/// decimals) with the median EPE3D after the mean, plus the point count.
pub fn format_table(rows: &[(String, FlowMetrics)]) -> String {
    let label_w = rows.iter().map(|(l, _)| l.chars().count()).max().unwrap_or(0).max("dataset".len());
    let mut out = format!("{:<label_w$}", "dataset");
    for h in HEADER {
        out += &format!(" {h:>10}");
    }
    out.push('\n');
    for (label, m) in rows {
        out += &format!("{label:<label_w$}");
        for v in [m.epe3d, m.epe3d_median, m.acc3d_strict, m.acc3d_relax, m.outliers3d, m.epe2d, m.acc2d] {
            out += &format!(" {:>10}", cell(v));
        }
        out += &format!(" {:>10}\n", m.n);
    }
    out
}

/// The line saying how a summary row was averaged.
fn averaging_note(s: &EvalSummary) -> String {
    format!(
        "mean over {} pairs of per-pair means{}; medEPE3D: median of all {} scored points; EPE2D, Acc2D: the {} in the camera's image\n",
        s.pairs - s.pairs_empty,
        if s.pairs_empty > 0 { format!(" ({} pairs with no point left out)", s.pairs_empty) } else { String::new() },
        s.mean.n,
        s.mean.n2d
    )
}

/// The table for one summary: its mean under `label`, with a line naming the averaging.
pub fn format_summary(label: &str, s: &EvalSummary) -> String {
    format_table(&[(label.to_string(), s.mean)]) + &averaging_note(s)
}

/// An evaluation run: the network's summary and those of the baselines on the same
/// points. JSON keeps the summary's fields at the top level.
#[derive(Clone, Debug, Serialize)]
pub struct EvalReport {
    /// What the data's ground truth describes (scene flow or ego-motion only).
    pub ground_truth: GroundTruth,
    /// The points scored (depth and ground cuts).
    pub protocol: Protocol,
    /// The network's summary.
    #[serde(flatten)]
    pub network: EvalSummary,
    /// By [`Baseline::key`]; empty unless asked for.
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub baselines: BTreeMap<&'static str, EvalSummary>,
    /// Every protocol point of the whole scans, network-only and refined (`--refine on`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub every_point: Option<EveryPoint>,
}

/// The flow of every point the protocol keeps, from the network (3-NN
/// interpolated beyond its samples) and refined, with Threeway EPE and,
/// for the refinement's labels, the moving-point IoU (mean over pairs).
#[derive(Clone, Debug, Serialize)]
pub struct EveryPoint {
    /// The network's flow (3-NN interpolated to every kept point), scored.
    pub network: EvalSummary,
    /// The refined flow, scored.
    pub refined: EvalSummary,
    /// Threeway EPE of the network's flow, mean over pairs.
    pub network_threeway: Threeway,
    /// Threeway EPE of the refined flow, mean over pairs.
    pub refined_threeway: Threeway,
    /// Mean over pairs with moving points (predicted or true); NaN when none.
    pub moving_iou: f64,
    /// Whether the classes came from labels files (else from the ground truth's rigid fit).
    pub labelled: bool,
}

/// The report as text: a note on ego-motion ground truth, one table row for the network
/// (under `label`) and one per baseline, and the averaging line.
pub fn format_report(label: &str, r: &EvalReport) -> String {
    let mut out = String::new();
    if r.ground_truth == GroundTruth::EgoMotion {
        out += "ground truth: ego-motion (poses.txt, calib.txt); it holds for static points only, so moving objects count as errors\n";
    }
    let mut rows = vec![(label.to_string(), r.network.mean)];
    for b in Baseline::ALL {
        if let Some(s) = r.baselines.get(b.key()) {
            rows.push((b.label().to_string(), s.mean));
        }
    }
    out += &format_table(&rows);
    out += &averaging_note(&r.network);
    if let Some(e) = &r.every_point {
        out += "\nevery point the protocol keeps (whole scans through the pipeline):\n";
        out += &format_table(&[("network".to_string(), e.network.mean), ("refined".to_string(), e.refined.mean)]);
        out += &format!(
            "Threeway EPE (m; classes from {}): {:>10} {:>10} {:>10} {:>10}\n",
            if e.labelled { "the labels" } else { "the ground truth's departure from its rigid fit" },
            "FG-dyn",
            "FG-static",
            "BG-static",
            "mean"
        );
        for (name, t) in [("network", &e.network_threeway), ("refined", &e.refined_threeway)] {
            out += &format!(
                "  {name:<8} {:>10} {:>10} {:>10} {:>10}\n",
                cell(t.foreground_dynamic),
                cell(t.foreground_static),
                cell(t.background_static),
                cell(t.mean)
            );
        }
        out += &format!("moving-point IoU of the refinement's labels: {}\n", cell(e.moving_iou));
    }
    out
}

/// JSON of a summary or report (NaN is written as null).
pub fn to_json<T: Serialize>(s: &T) -> Result<String> {
    serde_json::to_string_pretty(s).map_err(|e| crate::Error::invalid(format!("json: {e}")))
}
