//! Flow for every row of a real scan and what LiDAR odometry needs of it,
//! by concern: the paper's region ([`region`]), reading a scan ([`scan`]),
//! dense flow over several passes ([`dense`]), exact 3-NN interpolation
//! ([`nearest3`]) and the odometry helpers ([`odometry`]). Frame conversion
//! is the caller's (this works in the network frame). Everything is
//! re-exported here, so `halflow::scan_flow::X` paths stay as they were.

pub mod dense;
pub mod ground;
pub mod nearest3;
pub mod odometry;
pub mod region;
pub mod scan;

pub use dense::{dense_flow, DenseFlow};
pub use ground::ground_height;
pub use nearest3::{interpolate3, Nearest3};
pub use odometry::{net_to_velodyne, pair_flow, pair_increments, refined_pair_increments};
pub use region::{Region, GROUND_Y, MAX_DEPTH, MIN_DEPTH};
pub use scan::read_velodyne_scan;
