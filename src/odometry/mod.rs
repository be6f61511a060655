//! LiDAR odometry from scene flow: rigid fits (Kabsch, robust Cauchy IRLS), pose
//! chaining and frame conversion, and the KITTI odometry devkit metric. No GPU.

mod ground_truth;
mod kabsch;
mod metric;
mod poses;
mod rigid;

pub use ground_truth::check_ground_truth;
pub use kabsch::{kabsch, residuals, solve, solve_weighted, Solver};
pub use metric::{
    first_non_finite, kitti_metric, kitti_or_short_metric, short_length_metric, short_lengths, trajectory_distances, LengthError,
    MetricKind, MetricResult, KITTI_LENGTHS, KITTI_STEP,
};
pub use poses::{
    chain_increments, fit_of_flow, increment_from_fit, increment_from_flow, increments_of, next_output_pose, positions,
    read_rigid_poses, relative_to_first, to_camera_frame, to_sensor_frame,
};
pub use rigid::Rigid;

#[cfg(test)]
mod tests;
#[cfg(test)]
mod tests_metric;
