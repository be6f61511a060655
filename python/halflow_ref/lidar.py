"""LiDAR scans as the engine reads them: KITTI Velodyne .bin, the network
frame, and the paper's region (scan_flow::Region::LIDAR in the Rust code)."""
from pathlib import Path

import numpy as np

LIDAR_MAX_DEPTH = 35.0
LIDAR_GROUND_Y = -1.35


def read_velodyne_records(path):
    """(N, 4) float32 x, y, z, reflectance of a KITTI .bin. The size is checked in
    bytes: np.fromfile drops a trailing partial value, so a 17-byte file would
    pass a count of floats."""
    raw = Path(path).read_bytes()
    if len(raw) % 16:
        raise ValueError(f"{path}: size {len(raw)} bytes is not a multiple of 16 (float32 x, y, z, reflectance)")
    return np.frombuffer(raw, "<f4").reshape(-1, 4)


def read_velodyne(path):
    """(N, 3) float32 x, y, z of a KITTI .bin (float32 x, y, z, reflectance)."""
    return read_velodyne_records(path)[:, :3]


def velodyne_to_net(a):
    """Velodyne (x forward, y left, z up) -> network (x left, y up, z forward)."""
    return np.ascontiguousarray(a[:, [1, 2, 0]])


def lidar_region(p):
    """Mask of network-frame points with 0 < depth < 35 m and net y >= -1.35 m (ground removed)."""
    return (p[:, 2] > 0) & (p[:, 2] < LIDAR_MAX_DEPTH) & (p[:, 1] >= LIDAR_GROUND_Y)
