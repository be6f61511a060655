"""HALFlow 3D scene flow and LiDAR odometry on numpy arrays.

The engine runs hand-written WGSL kernels through wgpu: on any Vulkan GPU, or
on Mesa lavapipe (Vulkan on the CPU) where there is none.

Example::

    import halflow
    engine = halflow.Engine()                             # built-in weights, preset ft3d
    pc1 = halflow.read_cloud("data/kitti-00/000000.bin")  # (N, 3) float32, Velodyne frame
    pc2 = halflow.read_cloud("data/kitti-00/000001.bin")
    flow = engine.scan_flow(pc1, pc2)                     # one row per pc1 row, NaN outside the region

Errors carry the CLI's one-line text: ValueError for bad data (arrays, file
contents, weights, arguments), OSError (FileNotFoundError, PermissionError)
when the OS fails on a file, RuntimeError for the device.
"""

from ._halflow import Engine, FlowResult, Odometry, Region, __version__, adapters, convert, read_cloud, write_mcap

__all__ = ["Engine", "FlowResult", "Odometry", "Region", "__version__", "adapters", "convert", "read_cloud", "write_mcap"]
