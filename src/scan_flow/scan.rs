//! Reading a LiDAR scan into the network frame.

use crate::Result;

/// A LiDAR scan (KITTI Velodyne frame, any format [`crate::io::read_cloud`]
/// reads) in the network frame, non-finite points dropped.
pub fn read_velodyne_scan(path: &std::path::Path) -> Result<Vec<[f32; 3]>> {
    let mut cloud = crate::io::read_cloud(path)?;
    crate::io::drop_non_finite(&mut cloud);
    let mut points = cloud.points;
    crate::io::Frame::Velodyne.convert_all(crate::io::Frame::Net, &mut points);
    Ok(points)
}
