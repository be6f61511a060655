#!/usr/bin/env bash
# The whole test suite from a fresh machine: installs lavapipe (CPU Vulkan)
# if missing, then checks formatting and lints, runs the Rust tests on lavapipe
# and the Python reference and trainer tests.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -f /usr/share/vulkan/icd.d/lvp_icd.x86_64.json ] && [ "$(id -u)" = 0 ]; then
  bash .ci/install-lavapipe.sh
fi
# Tests run on lavapipe unless HALFLOW_ADAPTER picks another adapter.
export HALFLOW_ADAPTER="${HALFLOW_ADAPTER:-llvmpipe}"
cargo fmt --check
cargo clippy --release --all-targets -- -D warnings
# The build without embedded weights (scripts/device-prepare.sh) still compiles, lint-clean.
cargo clippy --release --no-default-features --lib --bins -- -D warnings
python3 -m pip install -q rosbags
cargo test --release
python3 -m pip install -q -e 'python[test,train]' ruff
ruff check python
python3 -m pytest -q python/tests
# The Python binding: builds its wheel (bindings/python, its own cargo target dir), then its tests,
# which compare it with target/release/halflow and run the Dask example on a local two-worker cluster.
(cd bindings/python && cargo fmt --check)
python3 -m pip install -q './bindings/python[test]'
ruff check --config bindings/python/pyproject.toml bindings/python examples/python
python3 -m pytest -q bindings/python/tests
