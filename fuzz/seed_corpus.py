"""Builds fuzz/corpus/<target>/ from the real fixtures (../shared/fixtures)
plus a few small files of each kind written here with the standard library.

Usage: python3 fuzz/seed_corpus.py   (from the repository root)
"""

import io
import pathlib
import shutil
import struct
import zipfile

ROOT = pathlib.Path(__file__).resolve().parent.parent
FIXTURES = next(p for p in [ROOT / "../shared/fixtures", ROOT / "../../shared/fixtures"] if p.exists())
PEER = FIXTURES / "peer-formats"
CORPUS = ROOT / "fuzz" / "corpus"


def npy(rows, dtype="<f4", fortran=False):
    order, code = dtype[0], {"f4": "f", "f8": "d"}[dtype[1:]]
    cols = len(rows[0])
    header = f"{{'descr': '{dtype}', 'fortran_order': {fortran}, 'shape': ({len(rows)}, {cols}), }}"
    header += " " * ((64 - (10 + len(header) + 1) % 64) % 64) + "\n"
    values = [r[j] for j in range(cols) for r in rows] if fortran else [v for r in rows for v in r]
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header.encode() + struct.pack(order + code * len(values), *values)


def npz(members):
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in members.items():
            z.writestr(name + ".npy", data)
    return out.getvalue()


def mask(flags):
    """A 1-d bool .npy (FlowNet3D's valid_mask1)."""
    header = f"{{'descr': '|b1', 'fortran_order': False, 'shape': ({len(flags)},), }}"
    header += " " * ((64 - (10 + len(header) + 1) % 64) % 64) + "\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header.encode() + bytes(flags)


def lzf_literals(data):
    """Valid LZF using literal runs only (at most 32 bytes each)."""
    out = bytearray()
    for i in range(0, len(data), 32):
        chunk = data[i : i + 32]
        out.append(len(chunk) - 1)
        out += chunk
    return bytes(out)


ROWS = [[1.0, 2.0, 3.0, 0.5], [-4.0, 5.5, 0.25, 0.1], [7.0, -8.0, 9.0, 1.0]]


def pcd_seeds():
    head = "VERSION 0.7\nFIELDS x y z intensity\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\nWIDTH 3\nHEIGHT 1\nPOINTS 3\n"
    ascii_ = head + "DATA ascii\n" + "".join(" ".join(str(v) for v in r) + "\n" for r in ROWS)
    binary = head.encode() + b"DATA binary\n" + b"".join(struct.pack("<4f", *r) for r in ROWS)
    columns = b"".join(struct.pack("<3f", *[r[k] for r in ROWS]) for k in range(4))
    packed = lzf_literals(columns)
    compressed = head.encode() + b"DATA binary_compressed\n" + struct.pack("<II", len(packed), len(columns)) + packed
    upper = ascii_.replace("FIELDS x y z intensity", "FIELDS X Y Z Intensity")
    return {"ascii.pcd": ascii_.encode(), "binary.pcd": binary, "compressed.pcd": compressed, "upper.pcd": upper.encode()}


def ply_seeds():
    head = "ply\nformat {} 1.0\ncomment end_header\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
    head += "property float intensity\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
    ascii_ = head.format("ascii") + "".join(" ".join(str(v) for v in r) + "\n" for r in ROWS) + "3 0 1 2\n"
    le = head.format("binary_little_endian").encode() + b"".join(struct.pack("<4f", *r) for r in ROWS)
    le += struct.pack("<B3i", 3, 0, 1, 2)
    be = head.format("binary_big_endian").encode() + b"".join(struct.pack(">4f", *r) for r in ROWS)
    be += struct.pack(">B3i", 3, 0, 1, 2)
    return {"ascii.ply": ascii_.encode(), "le.ply": le, "be.ply": be}


def pointcloud2_seeds():
    """PointCloud2 message bodies in both wire encodings (ROS 1 and CDR), from rosbags' serializers."""
    try:
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        print("read_pointcloud2: rosbags not installed (pip install rosbags), no seeds")
        return {}
    out = {}
    for store, name in [(Stores.ROS1_NOETIC, "ros1"), (Stores.ROS2_HUMBLE, "ros2")]:
        ts = get_typestore(store)
        msg_t, field_t = ts.types["sensor_msgs/msg/PointCloud2"], ts.types["sensor_msgs/msg/PointField"]
        header_t, time_t = ts.types["std_msgs/msg/Header"], ts.types["builtin_interfaces/msg/Time"]
        fields = [field_t(name=n, offset=4 * i, datatype=7, count=1) for i, n in enumerate(["x", "y", "z", "intensity"])]
        data = __import__("numpy").frombuffer(b"".join(struct.pack("<4f", *r) for r in ROWS), dtype="uint8")
        stamp = time_t(sec=1, nanosec=2)
        header = header_t(seq=0, stamp=stamp, frame_id="velodyne") if name == "ros1" else header_t(stamp=stamp, frame_id="velodyne")
        msg = msg_t(header=header, height=1, width=len(ROWS), fields=fields, is_bigendian=False, point_step=16,
                    row_step=16 * len(ROWS), data=data, is_dense=True)
        body = ts.serialize_ros1(msg, msg_t.__msgtype__) if name == "ros1" else ts.serialize_cdr(msg, msg_t.__msgtype__)
        out[f"{name}.msg"] = bytes(body)
    return out


def main():
    seeds = {
        "read_bin": {"kitti-head.bin": (FIXTURES / "kitti-odometry-00/000000.bin").read_bytes()[:4096]},
        "read_npy": {
            "c.npy": npy(ROWS),
            "f8.npy": npy(ROWS, "<f8"),
            "fortran.npy": npy(ROWS, ">f4", True),
        },
        "read_npz": {
            "pair.npz": npz({"pos1": npy(ROWS), "pos2": npy(ROWS, "<f8"), "gt": npy([r[:3] for r in ROWS])}),
            "points.npz": npz({"points": npy(ROWS, ">f8", True)}),
            "eval-pair.npz": npz(
                {"points1": npy(ROWS), "points2": npy(ROWS), "flow": npy([r[:3] for r in ROWS], "<f8"), "valid_mask1": mask([1, 0, 1])}
            ),
        },
        "read_ply": ply_seeds(),
        "read_pcd": pcd_seeds(),
        "read_las": {},
        "read_pointcloud2": pointcloud2_seeds(),
    }
    for p in sorted(PEER.iterdir()):
        target = {".pcd": "read_pcd", ".ply": "read_ply", ".las": "read_las", ".laz": "read_las"}.get(p.suffix)
        if target:
            seeds[target][p.name] = p.read_bytes()
    for target, files in seeds.items():
        d = CORPUS / target
        shutil.rmtree(d, ignore_errors=True)
        d.mkdir(parents=True)
        for name, data in files.items():
            (d / name).write_bytes(data)
        print(f"{target}: {len(files)} seeds")


if __name__ == "__main__":
    main()
