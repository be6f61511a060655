#!/usr/bin/env bash
# The main job from a fresh machine: installs lavapipe (CPU Vulkan) if no
# Vulkan driver is present, builds halflow, and computes scene flow for the
# shipped KITTI pair, refined by the scans' geometry: out/flow.npy (every
# point), out/flow.labels.npy (0 static, 1 moving, 2 unknown), out/flow.json
# (the ego-motion and the moving objects) and the picture out/flow.png.
set -euo pipefail
cd "$(dirname "$0")/.."
if ! ls /usr/share/vulkan/icd.d/*.json >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
  bash .ci/install-lavapipe.sh
fi
mkdir -p out
cargo run --release -- flow data/kitti-00/000000.bin data/kitti-00/000001.bin -o out/flow.npy --viz out/flow.png
