#!/usr/bin/env bash
# The real-GPU figures (docs/performance.md), one prepared command for a GPU
# machine without network access:
#   bash scripts/gpu-bench.sh [ITERS]
# First `bash scripts/device-prepare.sh` here, then carry what it made:
# target/slim/halflow (no embedded weights: the tree plus the 29 MB default
# binary exceed the machine's 64 MiB upload; the weights travel in the tree)
# and .gl (the Vulkan loader packages, unpacked there when it has none).
# Writes under $OUT (default gpu-bench/): info.txt (adapters, subgroups),
# bench-PRESET.txt (per pair and per stage, timestamp queries where offered),
# flow-kitti.npy (the shipped KITTI pair at seed 0) and nvidia-smi.txt. Check
# the flow against lavapipe's here:
#   target/release/halflow flow data/kitti-00/000000.bin data/kitti-00/000001.bin -o lvp.npy
# (same weights, preset and seed: the same sampled points, flows within 1e-4 m).
set -euo pipefail
cd "$(dirname "$0")/.."
ITERS="${1:-50}"
OUT="${OUT:-gpu-bench}"
source scripts/artifacts.sh
H="${HALFLOW_BIN:-$(device_halflow)}"
W=weights/halflow-sim.safetensors
mkdir -p "$OUT"
if [ -d .gl ] && ! ldconfig -p | grep -q libvulkan; then
  for f in .gl/*.deb; do dpkg -x "$f" /; done
  ldconfig
fi
NV=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
if [ -z "${VK_DRIVER_FILES:-}" ] && [ -f "$NV" ]; then export VK_DRIVER_FILES="$NV"; fi
nvidia-smi > "$OUT/nvidia-smi.txt" 2>&1 || true
"$H" info > "$OUT/info.txt" 2>&1
for p in ft3d kitti; do
  "$H" bench --weights "$W" --preset "$p" --iters "$ITERS" --data data/kitti-00 > "$OUT/bench-$p.txt" 2>&1
done
"$H" flow data/kitti-00/000000.bin data/kitti-00/000001.bin --weights "$W" -o "$OUT/flow-kitti.npy" > "$OUT/flow.txt" 2>&1
cat "$OUT/info.txt" "$OUT"/bench-*.txt
