//! Scene flow evaluation: the paper's metrics (NETWORK.md "Metrics"), its protocol
//! (depth < 35 m, KITTI ground removal), dataset discovery and result formatting.
//! No GPU: the caller supplies predictions (e.g. from the engine) as plain arrays.
//!
//! Typical use (CLI):
//! ```no_run
//! use halflow::eval::*;
//! # fn predict(a: &[[f32; 3]], b: &[[f32; 3]]) -> Vec<[f32; 3]> { a.to_vec() }
//! let mut results = Vec::new();
//! for src in discover_pairs(std::path::Path::new("data/KITTI_processed"))? {
//!     let pair = Protocol::KITTI.apply(&src.load()?.to_network_frame());
//!     let pred = predict(&pair.pc1, &pair.pc2);
//!     let m = flow_metrics(&pred, &pair.flow, &pair.pc1, &Camera::default())?;
//!     results.push(PairResult { name: pair.name, metrics: m });
//! }
//! let summary = EvalSummary::from_pairs(results);
//! print!("{}", format_summary("KITTI", &summary));
//! # Ok::<(), halflow::Error>(())
//! ```

mod dataset;
mod metrics;
mod protocol;
mod report;

pub use dataset::{discover_pairs, read_bin_points, read_npy_points, read_raw_xyz, Frame, PairData, PairSource};
pub use metrics::{flow_metrics, Camera, EvalSummary, FlowMetrics, PairResult, REL_EPS_2D, REL_EPS_3D};
pub use protocol::Protocol;
pub use report::{format_summary, format_table, to_json};

#[cfg(test)]
mod tests;
