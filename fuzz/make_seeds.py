"""Writes the seed corpora under fuzz/seeds/<target>/ from the real fixtures
(KITTI poses and calib, the released checkpoint's .index) and small crafted
files (safetensors and tensor bundles). Run from the repository root."""

import json
import shutil
import struct
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FIXTURES = ROOT.parent / "shared" / "fixtures"
if not FIXTURES.exists():
    FIXTURES = ROOT.parent.parent / "shared" / "fixtures"
CORPUS = ROOT / "fuzz" / "seeds"


def crc32c(data: bytes) -> int:
    crc = 0xFFFFFFFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = (crc >> 1) ^ (0x82F63B78 if crc & 1 else 0)
    return crc ^ 0xFFFFFFFF


def mask(crc: int) -> int:
    return (((crc >> 15) | (crc << 17)) + 0xA282EAD8) & 0xFFFFFFFF


def varint(v: int) -> bytes:
    out = bytearray()
    while v >= 0x80:
        out.append((v & 0x7F) | 0x80)
        v >>= 7
    out.append(v)
    return bytes(out)


def safetensors(tensors: dict, metadata: dict) -> bytes:
    header, data = {"__metadata__": metadata}, b""
    for name, (shape, values) in tensors.items():
        raw = struct.pack(f"<{len(values)}f", *values)
        header[name] = {"dtype": "F32", "shape": shape, "data_offsets": [len(data), len(data) + len(raw)]}
        data += raw
    text = json.dumps(header).encode()
    return struct.pack("<Q", len(text)) + text + data


def block(entries: list) -> bytes:
    out = bytearray()
    for key, value in entries:  # no prefix sharing: one restart at 0
        out += varint(0) + varint(len(key)) + varint(len(value)) + key + value
    return bytes(out) + struct.pack("<II", 0, 1)


def push_block(file: bytearray, contents: bytes) -> tuple:
    offset = len(file)
    file += contents + b"\0" + struct.pack("<I", mask(crc32c(contents + b"\0")))
    return offset, len(contents)


def bundle(variables: list) -> tuple:
    data, entries = b"", [(b"", bytes([0x08, 0x01, 0x1A, 0x02, 0x08, 0x01]))]
    for name, shape, values in sorted(variables):
        raw = struct.pack(f"<{len(values)}f", *values)
        dims = b"".join(b"\x12" + varint(len(d)) + d for d in (b"\x08" + varint(s) for s in shape))
        proto = b"\x08\x01\x12" + varint(len(dims)) + dims + b"\x20" + varint(len(data))
        proto += b"\x28" + varint(len(raw)) + b"\x35" + struct.pack("<I", mask(crc32c(raw)))
        entries.append((name.encode(), proto))
        data += raw
    file = bytearray()
    handle = push_block(file, block(entries))
    meta = push_block(file, block([]))
    index = push_block(file, block([(entries[-1][0], varint(handle[0]) + varint(handle[1]))]))
    footer = b"".join(varint(v) for v in (*meta, *index))
    file += footer.ljust(40, b"\0") + struct.pack("<Q", 0xDB4775248B80FB57)
    return bytes(file), data


def write(target: str, name: str, content: bytes) -> None:
    (CORPUS / target).mkdir(parents=True, exist_ok=True)
    (CORPUS / target / name).write_bytes(content)


def recording_seeds() -> dict:
    """Tiny recordings written by rosbags (an independent writer): ROS 1 bags with
    plain, lz4 and bz2 chunks, MCAP storage files plain, with zstd chunks and
    with zstd per message, and ROS 2 sqlite3 storage files plain and with zstd per
    message. Each has a 3-point cloud topic /points (2 messages)
    and a std_msgs/String topic /status. Empty when rosbags is not installed."""
    try:
        import numpy as np
        from rosbags.rosbag1 import Writer as Ros1Writer
        from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin
        from rosbags.rosbag2 import Writer as Ros2Writer
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        print("read_recording: rosbags not installed (pip install rosbags), no seeds")
        return {}
    import tempfile

    rows = [[1.0, 2.0, 3.0, 0.5], [-4.0, 5.5, 0.25, 0.1], [7.0, -8.0, 9.0, 1.0]]
    cloud_t, string_t = "sensor_msgs/msg/PointCloud2", "std_msgs/msg/String"

    def messages(ts, ros1):
        ty = ts.types
        fields = [ty["sensor_msgs/msg/PointField"](name=n, offset=4 * i, datatype=7, count=1) for i, n in enumerate("xyz")]
        data = np.frombuffer(b"".join(struct.pack("<4f", *r) for r in rows), dtype=np.uint8)
        for k in range(2):
            t = 1_700_000_000 * 10**9 + k * 100_000_000
            stamp = ty["builtin_interfaces/msg/Time"](sec=t // 10**9, nanosec=t % 10**9)
            header_t = ty["std_msgs/msg/Header"]
            header = header_t(seq=k, stamp=stamp, frame_id="velodyne") if ros1 else header_t(stamp=stamp, frame_id="velodyne")
            cloud = ty[cloud_t](header=header, height=1, width=3, fields=fields, is_bigendian=False, point_step=16,
                                row_step=48, data=data, is_dense=True)
            yield t, cloud, ty[string_t](data=f"scan {k}")

    def record(writer, ts, ros1, serialize):
        """The two clouds on /points, a string after each on /status."""
        with writer:
            points = writer.add_connection("/points", cloud_t, typestore=ts)
            status = writer.add_connection("/status", string_t, typestore=ts)
            for t, cloud, text in messages(ts, ros1):
                writer.write(points, t, serialize(cloud, cloud_t))
                writer.write(status, t + 1, serialize(text, string_t))

    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        ts = get_typestore(Stores.ROS1_NOETIC)
        for compression in [None, "LZ4", "BZ2"]:
            path = Path(tmp) / f"{compression}.bag"
            writer = Ros1Writer(path)
            if compression:
                writer.set_compression(Ros1Writer.CompressionFormat[compression])
            record(writer, ts, True, ts.serialize_ros1)
            out[f"{(compression or 'plain').lower()}.bag"] = path.read_bytes()
        ts = get_typestore(Stores.ROS2_HUMBLE)
        names = {None: "plain", CompressionMode.STORAGE: "zstd-chunks", CompressionMode.MESSAGE: "zstd-messages"}
        storages = [(StoragePlugin.MCAP, "mcap", mode) for mode in names]
        storages += [(StoragePlugin.SQLITE3, "db3", mode) for mode in (None, CompressionMode.MESSAGE)]
        for plugin, ext, mode in storages:
            bag = Path(tmp) / ext / f"ros2-{mode}"  # the folder name is written into the storage file
            writer = Ros2Writer(bag, version=9, storage_plugin=plugin)
            if mode:
                writer.set_compression(mode, CompressionFormat.ZSTD)
            record(writer, ts, False, ts.serialize_cdr)
            (storage,) = bag.glob(f"*.{ext}")
            out[f"{names[mode]}.{ext}"] = storage.read_bytes()
    return out


def main() -> None:
    shutil.rmtree(CORPUS, ignore_errors=True)
    kitti = FIXTURES / "kitti-odometry-00"
    write("read_poses", "kitti-00-poses.txt", (kitti / "poses.txt").read_bytes())
    write("read_calib", "kitti-00-calib.txt", (kitti / "calib.txt").read_bytes())
    write("read_calib", "velo-to-cam.txt", b"Tr_velo_to_cam: 0 -1 0 0 0 0 -1 0 1 0 0 0\nR0_rect: 1 0 0 0 1 0 0 0 1\n")

    real_index = (FIXTURES / "halflow-official.ckpt.index").read_bytes()
    write("read_tf_index", "halflow-official.ckpt.index", real_index)
    variables = [("flow3/biases", [3], [0.5, -1.0, 2.0]), ("beta1_power", [], [0.9]), ("fc1/bn/beta", [2], [1.0, 2.0])]
    index, data = bundle(variables)
    write("read_tf_index", "small.index", index)
    write("read_tf_bundle", "small-bundle", struct.pack("<I", len(index)) + index + data)
    write("read_tf_bundle", "real-index-zero-data", struct.pack("<I", len(real_index)) + real_index + bytes(4096))

    meta = {"format_version": "1", "network": "halflow", "source": "seed"}
    write("read_safetensors", "two-tensors.safetensors", safetensors({"flow3.bias": ([3], [0.5, -1.0, 2.0]), "fc1.bn.beta": ([2], [1.0, 2.0])}, meta))
    write("read_safetensors", "tf-names.safetensors", safetensors({"flow3/biases": ([3], [1.0, 2.0, 3.0]), "beta1_power": ([], [0.9])}, {}))
    # The real weights' header (every name of the manifest) with empty tensors.
    sim = (ROOT / "weights" / "halflow-sim.safetensors").read_bytes()
    header = json.loads(sim[8 : 8 + struct.unpack("<Q", sim[:8])[0]])
    # Only the metadata the reader interprets: the seed stays the same when the default weights change.
    header["__metadata__"] = {k: header["__metadata__"][k] for k in ("format_version", "network", "preset")}
    for name, entry in header.items():
        if name != "__metadata__":
            entry["shape"], entry["data_offsets"] = [0] + entry["shape"][1:], [0, 0]
    text = json.dumps(header).encode()
    write("read_safetensors", "sim-header.safetensors", struct.pack("<Q", len(text)) + text)

    for name, content in recording_seeds().items():
        write("read_recording", name, content)


if __name__ == "__main__":
    main()
