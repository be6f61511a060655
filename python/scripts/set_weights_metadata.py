"""Rewrite the `__metadata__` of a safetensors weights file, tensor bytes unchanged.

    python python/scripts/set_weights_metadata.py weights/halflow-sim.safetensors \
        --set source="halflow_train checkpoint, ..." --set date=2026-12-24 [--drop KEY] [--check]

Only the JSON header changes (tensor entries, their order and data offsets are
kept; the header is padded with spaces to a multiple of 8 bytes, as the
trainer's exporter writes it). The new file is written beside the old one and
renamed over it after every tensor's bytes have been compared with the
original's, byte for byte. `--check` prints the metadata and changes nothing.
Standard library only.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import struct
import sys


def read(path: str) -> tuple[dict, bytes]:
    """The header (as an ordered dict) and the data section of a safetensors file."""
    with open(path, "rb") as f:
        blob = f.read()
    if len(blob) < 8:
        raise ValueError(f"{path}: shorter than a safetensors header")
    (n,) = struct.unpack("<Q", blob[:8])
    if 8 + n > len(blob):
        raise ValueError(f"{path}: header of {n} bytes past the end of the file")
    return json.loads(blob[8 : 8 + n]), blob[8 + n :]


def tensors(header: dict, data: bytes) -> dict[str, bytes]:
    """Each tensor's bytes, by name."""
    out = {}
    for name, entry in header.items():
        if name == "__metadata__":
            continue
        a, b = entry["data_offsets"]
        out[name] = data[a:b]
    return out


def encode(header: dict) -> bytes:
    """The 8-byte length and the JSON header, padded with spaces to a multiple of 8."""
    text = json.dumps(header, separators=(",", ":"), ensure_ascii=False).encode()
    text += b" " * (-len(text) % 8)
    return struct.pack("<Q", len(text)) + text


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("path")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--drop", action="append", default=[], metavar="KEY")
    ap.add_argument("--check", action="store_true", help="print the metadata, change nothing")
    a = ap.parse_args(argv)

    header, data = read(a.path)
    meta = dict(header.get("__metadata__", {}))
    if a.check:
        print(json.dumps(meta, indent=1, ensure_ascii=False))
        print(f"{len(header) - ('__metadata__' in header)} tensors, data sha256 {hashlib.sha256(data).hexdigest()}")
        return 0
    for kv in a.set:
        key, sep, value = kv.partition("=")
        if not sep or not key:
            ap.error(f"--set {kv!r}: expected KEY=VALUE")
        meta[key] = value
    for key in a.drop:
        meta.pop(key, None)

    new_header = {k: v for k, v in header.items() if k != "__metadata__"}
    new_header["__metadata__"] = meta
    blob = encode(new_header) + data

    tmp = a.path + ".tmp"
    with open(tmp, "wb") as f:
        f.write(blob)
    h2, d2 = read(tmp)
    before, after = tensors(header, data), tensors(h2, d2)
    if list(before) != list(after) or any(before[k] != after[k] for k in before) or d2 != data:
        os.unlink(tmp)
        print(f"{a.path}: tensor bytes differ after rewriting; file left unchanged", file=sys.stderr)
        return 1
    os.replace(tmp, a.path)
    print(f"{a.path}: metadata rewritten; {len(before)} tensors identical byte for byte "
          f"(data sha256 {hashlib.sha256(data).hexdigest()})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
