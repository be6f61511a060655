#!/usr/bin/env bash
# The CPU training run of the matching recipe (weights/README.md), in the background:
#   nohup bash scripts/train-cpu.sh [MINUTES] [INIT_WEIGHTS] > train.log 2>&1 &
# Resumes RUN (default runs/sim-seq) when its checkpoint exists; otherwise starts
# a new run from INIT_WEIGHTS (default: the latest exported in-progress weights,
# weights/training/, else the default weights; fresh optimiser). Simulates its data under SIM (default
# sim/, deterministic from the seeds, never committed) when missing. Export and
# commit at every stopping point:
#   mkdir -p weights/training && python -m halflow_train.export runs/sim-seq/checkpoint.npz -o weights/training/halflow-sim-seq-stepN.safetensors
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/artifacts.sh
MIN="${1:-120}"
INIT="${2:-$(latest_training_weights)}"
INIT="${INIT:-weights/halflow-sim.safetensors}"
SIM="${SIM:-$PWD/sim}"
RUN="${RUN:-$PWD/runs/sim-seq}"
# The learning rate halves every DECAY steps: size it to the steps the run
# has time for (2026-12-23's run 9, from trained weights: 4e-5 halving every
# 3,000; its validation was best near step 2,000 of 3,832).
LR="${LR:-4e-5}"
DECAY="${DECAY:-3000}"
# Floor of the decayed rate: the halving stops here (the trainer's default
# 1e-5 kept run r12's 1e-5 constant whatever DECAY said).
MIN_LR="${MIN_LR:-1e-5}"
# Steps over which the rate ramps up from 0: a fresh Adam on trained weights
# otherwise takes full-size first steps (a 5e-4 restart undid part of a run).
WARMUP="${WARMUP:-100}"
# Decay of the parameters' moving average that is validated and exported (0: off):
# one pair per step makes the last step's weights noisy.
EMA="${EMA:-0.998}"
# STILL and GAP_P (the extra motion and frame gaps): scripts/training-data.sh.
H="${HALFLOW_BIN:-$PWD/target/release/halflow}"
[ -x "$H" ] || cargo build --release -q
source scripts/training-data.sh
INIT="$(realpath "$INIT")"
cd python
exec nice -n 10 python3 -m halflow_train.train "$RUN" "${DATA[@]}" \
  "${VAL[@]}" --data-weights "$WEIGHTS" \
  --init-weights "$INIT" --freeze-bn-at 0 \
  --lr "$LR" --decay-steps "$DECAY" --min-lr "$MIN_LR" --warmup-steps "$WARMUP" --ema "$EMA" --steps 100000 --val-every 500 --ckpt-every 100 \
  "${MOTION[@]}" --time-budget "$MIN"
