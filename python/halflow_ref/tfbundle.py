"""Reader of a TensorFlow tensor-bundle `.index` file (an SSTable of
BundleEntryProto records), enough to list variable names, dtypes and shapes.

SSTable: a 48-byte footer = metaindex BlockHandle + index BlockHandle
(varint offset, varint size each, zero-padded to 40 bytes) + 8-byte magic
0xdb4775248b80fb57 (LE). Each block is followed by a 5-byte trailer
(compression type, crc32c); entries are prefix-compressed keys
(shared varint, unshared varint, value_len varint, key delta, value) with a
uint32 restart array and its uint32 count at the block end.
"""
import struct

MAGIC = 0xDB4775248B80FB57
DTYPE_NAMES = {1: "float32", 2: "float64", 3: "int32", 4: "uint8", 9: "int64", 10: "bool", 19: "float16"}


def _varint(buf, pos):
    result = shift = 0
    while True:
        b = buf[pos]
        pos += 1
        result |= (b & 0x7F) << shift
        if b < 0x80:
            return result, pos
        shift += 7


def _block(data, offset, size, path):
    if offset + size + 5 > len(data):
        raise ValueError(f"{path}: block {offset}+{size} beyond end of file")
    if data[offset + size] != 0:
        raise ValueError(f"{path}: compressed block (type {data[offset + size]}) not supported")
    return data[offset:offset + size]


def _entries(block):
    """Yields (key, value) of one block."""
    (nrestart,) = struct.unpack_from("<I", block, len(block) - 4)
    end = len(block) - 4 - 4 * nrestart
    pos, key = 0, b""
    while pos < end:
        shared, pos = _varint(block, pos)
        unshared, pos = _varint(block, pos)
        vlen, pos = _varint(block, pos)
        key = key[:shared] + bytes(block[pos:pos + unshared])
        pos += unshared
        yield key, bytes(block[pos:pos + vlen])
        pos += vlen


def _proto_fields(buf):
    """Yields (field_number, wire_type, value) of a protobuf message."""
    pos = 0
    while pos < len(buf):
        tag, pos = _varint(buf, pos)
        field, wt = tag >> 3, tag & 7
        if wt == 0:
            v, pos = _varint(buf, pos)
        elif wt == 1:
            v = struct.unpack_from("<Q", buf, pos)[0]; pos += 8
        elif wt == 2:
            n, pos = _varint(buf, pos)
            v = buf[pos:pos + n]; pos += n
        elif wt == 5:
            v = struct.unpack_from("<I", buf, pos)[0]; pos += 4
        else:
            raise ValueError(f"unsupported protobuf wire type {wt}")
        yield field, wt, v


def parse_entry(value):
    """BundleEntryProto -> dict(dtype, shape, shard_id, offset, size, crc32c)."""
    e = {"dtype": 0, "shape": [], "shard_id": 0, "offset": 0, "size": 0, "crc32c": None}
    for f, _, v in _proto_fields(value):
        if f == 1:
            e["dtype"] = v
        elif f == 2:  # TensorShapeProto: repeated Dim dim = 2 { int64 size = 1 }
            for sf, _, sv in _proto_fields(v):
                if sf == 2:
                    size = 0
                    for df, _, dv in _proto_fields(sv):
                        if df == 1:
                            size = dv
                    e["shape"].append(size)
        elif f == 3:
            e["shard_id"] = v
        elif f == 4:
            e["offset"] = v
        elif f == 5:
            e["size"] = v
        elif f == 6:
            e["crc32c"] = v
    return e


def read_index(path):
    """Returns {name: entry dict}; the empty key (BundleHeaderProto) is skipped."""
    with open(path, "rb") as fh:
        data = fh.read()
    if len(data) < 48:
        raise ValueError(f"{path}: too short for an SSTable footer")
    (magic,) = struct.unpack_from("<Q", data, len(data) - 8)
    if magic != MAGIC:
        raise ValueError(f"{path}: bad SSTable magic {magic:#x}")
    footer = data[len(data) - 48:]
    _, p = _varint(footer, 0)
    _, p = _varint(footer, p)  # metaindex handle (unused)
    ioff, p = _varint(footer, p)
    isize, p = _varint(footer, p)
    out = {}
    for _, handle in _entries(_block(data, ioff, isize, path)):
        boff, q = _varint(handle, 0)
        bsize, _ = _varint(handle, q)
        for key, value in _entries(_block(data, boff, bsize, path)):
            if key:
                out[key.decode("utf-8")] = parse_entry(value)
    return out


def is_optimiser_state(name):
    """Adam slots, beta powers and the step counter (`Variable`)."""
    return "/Adam" in name or "beta1_power" in name or "beta2_power" in name or "Variable" in name
