#!/usr/bin/env bash
# Times the engine and the Python float64 reference on the same KITTI pair,
# same machine, same run (the target: time per pair <= the reference's); with
# JAX=1 also the trainer's jitted JAX forward (float32, XLA on the CPU), a
# framework's yardstick (needs python[train]).
set -euo pipefail
cd "$(dirname "$0")/.."
ITERS="${ITERS:-5}"
cargo build --release -q
python3 -m pip install -q -e python >/dev/null
./target/release/halflow bench --preset "${PRESET:-ft3d}" --iters "$ITERS" --no-stages
python3 python/scripts/flow_pair.py data/kitti-00/000000.bin data/kitti-00/000001.bin --preset "${PRESET:-ft3d}" --iters "$ITERS"
if [ "${JAX:-0}" = 1 ]; then
  python3 python/scripts/flow_pair.py data/kitti-00/000000.bin data/kitti-00/000001.bin --preset "${PRESET:-ft3d}" --iters "$ITERS" --backend jax
fi
