//! Scene flow evaluation: the paper's metrics (NETWORK.md "Metrics"), its protocol
//! (depth < 35 m, KITTI ground removal), dataset discovery (ego-motion ground truth for
//! KITTI odometry scans included), trivial baselines and result formatting.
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
//!     results.push(PairResult::score(pair.name, &pred, &pair.flow, &pair.pc1, &Camera::default())?);
//! }
//! let summary = EvalSummary::from_pairs(results);
//! print!("{}", format_summary("KITTI", &summary));
//! # Ok::<(), halflow::Error>(())
//! ```

mod baselines;
mod dataset;
pub mod ego_motion;
mod metrics;
mod protocol;
mod report;
pub mod threeway;

pub use baselines::Baseline;
pub use dataset::{discover_pairs, read_bin_points, read_npy_points, read_raw_xyz, Frame, GroundTruth, PairData, PairSource};
pub use metrics::{flow_metrics, median, Camera, EvalSummary, FlowMetrics, PairResult, REL_EPS_2D, REL_EPS_3D};
pub use protocol::Protocol;
pub use report::{format_report, format_summary, format_table, to_json, EvalReport, EveryPoint};
pub use threeway::{moving_iou, Classes, Threeway};

#[cfg(test)]
mod tests;
