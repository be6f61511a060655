//! Print-ready results: a fixed-width table in the paper's column order and JSON.

use super::{EvalSummary, FlowMetrics};
use crate::Result;

const HEADER: [&str; 7] = ["EPE3D(m)", "Acc3DS", "Acc3DR", "Outliers3D", "EPE2D(px)", "Acc2D", "points"];

fn cell(v: f64) -> String {
    if v.is_nan() { "-".to_string() } else { format!("{v:.4}") }
}

/// A fixed-width table, one row per (label, metrics), columns as in the paper's Table
/// (EPE3D, Acc3D Strict, Acc3D Relax, Outliers3D, EPE2D, Acc2D; shares as fractions, 4
/// decimals), plus the point count.
pub fn format_table(rows: &[(String, FlowMetrics)]) -> String {
    let label_w = rows.iter().map(|(l, _)| l.chars().count()).max().unwrap_or(0).max("dataset".len());
    let mut out = format!("{:<label_w$}", "dataset");
    for h in HEADER {
        out += &format!(" {h:>10}");
    }
    out.push('\n');
    for (label, m) in rows {
        out += &format!("{label:<label_w$}");
        for v in [m.epe3d, m.acc3d_strict, m.acc3d_relax, m.outliers3d, m.epe2d, m.acc2d] {
            out += &format!(" {:>10}", cell(v));
        }
        out += &format!(" {:>10}\n", m.n);
    }
    out
}

/// The table for one summary: its mean under `label`, with a line naming the averaging.
pub fn format_summary(label: &str, s: &EvalSummary) -> String {
    let mut out = format_table(&[(label.to_string(), s.mean)]);
    out += &format!(
        "mean over {} pairs of per-pair means{}\n",
        s.pairs - s.pairs_empty,
        if s.pairs_empty > 0 { format!(" ({} pairs with no point left out)", s.pairs_empty) } else { String::new() }
    );
    out
}

/// JSON of a summary (NaN is written as null).
pub fn to_json(s: &EvalSummary) -> Result<String> {
    serde_json::to_string_pretty(s).map_err(|e| crate::Error::invalid(format!("json: {e}")))
}
