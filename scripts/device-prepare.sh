#!/usr/bin/env bash
# What the GPU machine needs beside the tree (it has no network, no Rust and
# no Vulkan loader), within its upload limit (64 MiB for the tree and the
# carried paths together):
#   bash scripts/device-prepare.sh
# Builds target/slim/halflow: the release binary without the embedded default
# weights (cargo feature `default-weights` off; they travel in the tree as
# weights/halflow-sim.safetensors), stripped: about 10 MB against 29 MB.
# Downloads the Vulkan loader packages into .gl/ (amd64, from this machine's
# apt sources). Prints the upload total and fails above the limit. Then run
# there, carrying ["target/slim/halflow", ".gl"]:
#   bash scripts/gpu-bench.sh        (the real-GPU figures)
#   bash scripts/train-gpu.sh 9      (a training run)
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/artifacts.sh
cargo build --release --no-default-features --target-dir target/slim --bin halflow
strip -o "$SLIM_HALFLOW" target/slim/release/halflow
if [ ! -d .gl ]; then
  lists=$(mktemp -d)
  mkdir -p .gl "$lists/partial"
  o=(-oAPT::Architecture=amd64 -oAPT::Architectures=amd64 "-oDir::State::Lists=$lists")
  apt-get "${o[@]}" update -qq
  (cd .gl && apt-get "${o[@]}" download libvulkan1 libegl1 libglvnd0 libopengl0 libgl1 libglx0 libgles2)
  rm -rf "$lists"
fi
# Everything the machine receives: tracked and untracked-but-not-ignored files, and the carry.
tree=$(git ls-files -z --cached --others --exclude-standard | xargs -0 du -cb 2>/dev/null | awk 'END {print $1}')
carry=$(du -cb "$SLIM_HALFLOW" .gl | awk 'END {print $1}')
total=$((tree + carry))
limit=$((64 * 1024 * 1024))
awk -v t="$tree" -v c="$carry" 'BEGIN {printf "upload: tree %.1f MiB + carry %.1f MiB = %.1f MiB of 64\n", t / 2^20, c / 2^20, (t + c) / 2^20}'
if [ "$total" -gt "$limit" ]; then
  echo "error: the upload exceeds the device's 64 MiB limit: drop files from the tree (e.g. superseded weights/training/ exports)" >&2
  exit 1
fi
