"""LiDAR scans as the engine reads them: KITTI Velodyne .bin, the network
frame, and the paper's region (scan_flow::Region::LIDAR in the Rust code)."""
import numpy as np

LIDAR_MAX_DEPTH = 35.0
LIDAR_GROUND_Y = -1.35


def read_velodyne(path):
    """(N, 3) float32 x, y, z of a KITTI .bin (float32 x, y, z, reflectance)."""
    a = np.fromfile(path, "<f4")
    if a.size % 4:
        raise ValueError(f"{path}: size is not a multiple of 16 bytes (float32 x, y, z, reflectance)")
    return a.reshape(-1, 4)[:, :3]


def velodyne_to_net(a):
    """Velodyne (x forward, y left, z up) -> network (x left, y up, z forward)."""
    return np.ascontiguousarray(a[:, [1, 2, 0]])


def lidar_region(p):
    """Mask of network-frame points with 0 < depth < 35 m and net y >= -1.35 m (ground removed)."""
    return (p[:, 2] > 0) & (p[:, 2] < LIDAR_MAX_DEPTH) & (p[:, 1] >= LIDAR_GROUND_Y)
