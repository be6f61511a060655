"""Write a `halflow simulate` sequence as a recording, with the `rosbags` package.

The recording tests (tests/recordings.rs) run this to get ROS 1 bags, ROS 2
bags (sqlite3 and MCAP storage) and plain MCAP files written by a writer that
is independent of halflow's reader. Each scan `velodyne/%06d.bin` becomes one
`sensor_msgs/PointCloud2` message on TOPIC, stamped BASE + k * 0.1 s (the
receive time and the header stamp alike). A second topic (`/status`,
std_msgs/String, two messages per scan) is there so that a reader has to pick
the right one.

Layouts of the cloud (the point values, and so the odometry, are the same):
  plain   x, y, z, intensity float32 little-endian, point_step 16, 1 x N, dense.
  padded  fields in the order intensity, ring (uint16), x, y, z, point_step 24
          (bytes 20..24 are padding), 2 rows with row_step padding of 8 bytes;
          an odd scan's last cell is a NaN point, and is_dense is false.
  f64be   x, y, z float64 big-endian (exact for float32 values), point_step 32.

Usage: write_recording.py KIND SIM_DIR OUT [--topic /points] [--layout plain] [--compression none]
  KIND: ros1 (OUT.bag), ros2-db3 (OUT folder), ros2-mcap (OUT folder),
  mcap (OUT.mcap: the MCAP storage file alone, without the bag's metadata.yaml).
  --compression: ros1 chunks bz2 or lz4; ROS 2 (zstd) message (each message),
  storage (MCAP chunks), file (whole storage files).
"""

import argparse
import shutil
import struct
import sys
import tempfile
from pathlib import Path

import numpy as np
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin
from rosbags.rosbag2 import Writer as Ros2Writer
from rosbags.typesys import Stores, get_typestore

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # halflow_ref without an install
from halflow_ref.lidar import read_velodyne_records  # noqa: E402

BASE_SEC = 1_700_000_000
PERIOD_NS = 100_000_000
FLOAT32, FLOAT64, UINT16 = 7, 8, 4


def cloud_bytes(scan, layout):
    """(fields, height, width, point_step, row_step, big_endian, data, dense) for a (N, 4) float32 scan."""
    n = len(scan)
    if layout == "plain":
        fields = [("x", 0, FLOAT32), ("y", 4, FLOAT32), ("z", 8, FLOAT32), ("intensity", 12, FLOAT32)]
        return fields, 1, n, 16, 16 * n, False, scan.astype("<f4").tobytes(), True
    if layout == "f64be":
        fields = [("x", 0, FLOAT64), ("y", 8, FLOAT64), ("z", 16, FLOAT64), ("intensity", 24, FLOAT64)]
        return fields, 1, n, 32, 32 * n, True, scan.astype(">f8").tobytes(), True
    if layout == "padded":
        fields = [("intensity", 0, FLOAT32), ("ring", 4, UINT16), ("x", 8, FLOAT32), ("y", 12, FLOAT32), ("z", 16, FLOAT32)]
        width = (n + 1) // 2
        cells = np.full((2 * width, 4), np.nan, dtype="<f4")
        cells[:n] = scan
        point_step, row_step = 24, 24 * width + 8
        rows = []
        for r in range(2):
            row = bytearray()
            for c in range(width):
                x, y, z, i = cells[r * width + c]
                row += struct.pack("<fH2x3f4x", i, (r * width + c) % 64, x, y, z)
            rows.append(bytes(row) + b"\xee" * 8)
        return fields, 2, width, point_step, row_step, False, b"".join(rows), n % 2 == 0
    raise SystemExit(f"unknown layout {layout}")


def messages(typestore, scans, layout, ros1, frame_id="velodyne"):
    """(timestamp ns, PointCloud2) for each scan."""
    types = typestore.types
    cloud, field, header = types["sensor_msgs/msg/PointCloud2"], types["sensor_msgs/msg/PointField"], types["std_msgs/msg/Header"]
    time = types["builtin_interfaces/msg/Time"]
    for k, path in enumerate(scans):
        scan = read_velodyne_records(path)
        fields, height, width, point_step, row_step, big, data, dense = cloud_bytes(scan, layout)
        stamp_ns = BASE_SEC * 1_000_000_000 + k * PERIOD_NS
        stamp = time(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000)
        hdr = header(seq=k, stamp=stamp, frame_id=frame_id) if ros1 else header(stamp=stamp, frame_id=frame_id)
        pfs = [field(name=name, offset=off, datatype=dt, count=1) for name, off, dt in fields]
        msg = cloud(
            header=hdr,
            height=height,
            width=width,
            fields=pfs,
            is_bigendian=big,
            point_step=point_step,
            row_step=row_step,
            data=np.frombuffer(data, dtype=np.uint8),
            is_dense=dense,
        )
        yield stamp_ns, msg


def status(typestore, k):
    return typestore.types["std_msgs/msg/String"](data=f"scan {k}")


def write_ros1(out, scans, topic, layout, compression, frame_id="velodyne"):
    typestore = get_typestore(Stores.ROS1_NOETIC)
    cloud_type, string_type = "sensor_msgs/msg/PointCloud2", "std_msgs/msg/String"
    writer = Ros1Writer(out)
    if compression != "none":
        writer.set_compression(Ros1Writer.CompressionFormat[compression.upper()])
    with writer:
        points = writer.add_connection(topic, cloud_type, typestore=typestore)
        other = writer.add_connection("/status", string_type, typestore=typestore)
        for k, (t, msg) in enumerate(messages(typestore, scans, layout, ros1=True, frame_id=frame_id)):
            writer.write(other, t, typestore.serialize_ros1(status(typestore, k), string_type))
            writer.write(points, t, typestore.serialize_ros1(msg, cloud_type))
            writer.write(other, t + 1, typestore.serialize_ros1(status(typestore, k), string_type))


def write_ros2(out, scans, topic, layout, plugin, compression, frame_id="velodyne"):
    typestore = get_typestore(Stores.ROS2_HUMBLE)
    cloud_type, string_type = "sensor_msgs/msg/PointCloud2", "std_msgs/msg/String"
    writer = Ros2Writer(out, version=9, storage_plugin=plugin)
    if compression != "none":
        writer.set_compression(CompressionMode[compression.upper()], CompressionFormat.ZSTD)
    with writer:
        points = writer.add_connection(topic, cloud_type, typestore=typestore)
        other = writer.add_connection("/status", string_type, typestore=typestore)
        for k, (t, msg) in enumerate(messages(typestore, scans, layout, ros1=False, frame_id=frame_id)):
            writer.write(other, t, typestore.serialize_cdr(status(typestore, k), string_type))
            writer.write(points, t, typestore.serialize_cdr(msg, cloud_type))
            writer.write(other, t + 1, typestore.serialize_cdr(status(typestore, k), string_type))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("kind", choices=["ros1", "ros2-db3", "ros2-mcap", "mcap"])
    ap.add_argument("sim_dir", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--topic", default="/points")
    ap.add_argument("--frame-id", default="velodyne", help="header.frame_id of the clouds")
    ap.add_argument("--layout", choices=["plain", "padded", "f64be"], default="plain")
    ap.add_argument("--compression", choices=["none", "bz2", "lz4", "message", "storage", "file"], default="none")
    a = ap.parse_args()
    if (a.compression in ("bz2", "lz4")) != (a.kind == "ros1") and a.compression != "none":
        sys.exit(f"--compression {a.compression} does not apply to {a.kind}")
    scans = sorted((a.sim_dir / "velodyne").glob("*.bin"))
    if not scans:
        sys.exit(f"{a.sim_dir}: no velodyne/*.bin scans")
    if a.kind == "ros1":
        write_ros1(a.out, scans, a.topic, a.layout, a.compression, a.frame_id)
    elif a.kind == "ros2-db3":
        write_ros2(a.out, scans, a.topic, a.layout, StoragePlugin.SQLITE3, a.compression, a.frame_id)
    elif a.kind == "ros2-mcap":
        write_ros2(a.out, scans, a.topic, a.layout, StoragePlugin.MCAP, a.compression, a.frame_id)
    else:
        with tempfile.TemporaryDirectory() as tmp:
            bag = Path(tmp) / "bag"
            write_ros2(bag, scans, a.topic, a.layout, StoragePlugin.MCAP, a.compression, a.frame_id)
            (storage,) = bag.glob("*.mcap")
            shutil.copyfile(storage, a.out)


if __name__ == "__main__":
    main()
