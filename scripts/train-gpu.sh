#!/usr/bin/env bash
# One prepared training run on a GPU machine (CUDA JAX + optax, no network):
#   bash scripts/train-gpu.sh [MINUTES] [BATCH]
# Needs a halflow binary there to simulate the data: `bash
# scripts/device-prepare.sh` here, then carry target/slim/halflow (built without
# the embedded weights: the tree plus the 29 MB default binary exceed the
# machine's 64 MiB upload; HALFLOW_BIN defaults to it when present).
# Starts from the latest in-progress export (weights/training/, as
# train-cpu.sh; INIT overrides), with the CPU run's matching recipe
# (python/README.md, weights/README.md) but BATCH pairs per step and the
# layer-0 search in the graph. Writes under $OUT (default gpu-run/):
# halflow-gpu.safetensors (the weights), log.jsonl, train.txt (stdout),
# nvidia-smi.txt. Bring them back, score with `bash scripts/model-card.sh
# gpu-run/halflow-gpu.safetensors`, and commit if better than the CPU run's.
set -euo pipefail
cd "$(dirname "$0")/.."
MIN="${1:-10}"
BATCH="${2:-16}"
OUT="${OUT:-gpu-run}"
source scripts/artifacts.sh
H="${HALFLOW_BIN:-$(device_halflow)}"
INIT="${INIT:-$(latest_training_weights)}"
INIT="${INIT:-weights/halflow-sim.safetensors}"
SIM="${SIM:-/tmp/halflow-sim}"
mkdir -p "$OUT" "$SIM"
nvidia-smi > "$OUT/nvidia-smi.txt" 2>&1 || true
source scripts/training-data.sh
export PYTHONPATH="$PWD/python${PYTHONPATH:+:$PYTHONPATH}"
python3 -c 'import jax; print("jax", jax.__version__, jax.devices())' | tee "$OUT/train.txt"
python3 -m halflow_train.train "$OUT/run" "${DATA[@]}" \
  "${VAL[@]}" --data-weights "$WEIGHTS" \
  --init-weights "$INIT" --freeze-bn-at 0 \
  --batch "$BATCH" --knn-in-graph --loader-threads 12 \
  --lr "${LR:-5e-4}" --warmup-steps "${WARMUP:-100}" --ema "${EMA:-0.995}" --decay-steps 4000 --steps 1000000 --val-every 200 --log-every 10 --ckpt-every 100 \
  "${MOTION[@]}" --time-budget "$MIN" 2>&1 | tee -a "$OUT/train.txt"
python3 -m halflow_train.export "$OUT/run/checkpoint.npz" -o "$OUT/halflow-gpu.safetensors" \
  --note "scripts/train-gpu.sh from $INIT: sim-seq streets ${STREETS[0]}-${STREETS[-1]} + flying 21, batch $BATCH, $MIN min"
cp "$OUT/run/log.jsonl" "$OUT/log.jsonl"
rm -rf "$OUT/run"   # the checkpoint (optimiser state) is large; the weights are what comes back
