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
    for name, entry in header.items():
        if name != "__metadata__":
            entry["shape"], entry["data_offsets"] = [0] + entry["shape"][1:], [0, 0]
    text = json.dumps(header).encode()
    write("read_safetensors", "sim-header.safetensors", struct.pack("<Q", len(text)) + text)


if __name__ == "__main__":
    main()
