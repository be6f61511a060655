# Sourced (from the repository root) by the training and device scripts: where
# the files they share are.
# The binary scripts/device-prepare.sh builds for a GPU machine without network (no embedded weights).
SLIM_HALFLOW=target/slim/halflow
# The latest in-progress export of the matching recipe (weights/training/); empty when none.
latest_training_weights() {
  { ls -1 weights/training/halflow-sim-seq-step*.safetensors 2>/dev/null || true; } | sort -V | tail -1
}
# The binary to run on that machine: the slim one when built, else the release one.
device_halflow() {
  if [ -x "$SLIM_HALFLOW" ]; then echo "$SLIM_HALFLOW"; else echo target/release/halflow; fi
}
