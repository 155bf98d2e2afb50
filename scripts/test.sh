#!/usr/bin/env bash
# The test suite: the Python environment the tests use (numpy reads the
# .npz samples, onnxruntime runs the ONNX models, PyTorch runs the training
# smoke test, ruff lints the Python), the checks before the tests
# (scripts/lint.sh: formatting, clippy, docs, ruff), then every Rust test in
# release mode, the posebench6d wheel (built after the tests, from the
# release artefacts they leave) and its tests (pytest). Each step says what
# it does on stderr.
set -euo pipefail
cd "$(dirname "$0")/.."
# A line every 20 s on stderr, in a terminal too (a long test prints nothing
# until it ends).
source scripts/ticker.sh
start_ticker "test: still running"
trap stop_ticker EXIT
# In CI the HTML report test must run: Debian's Chromium (apt) if missing.
# Elsewhere that test is skipped with a note when Chromium is absent.
if [ "${CI:-}" = "true" ]; then
    bash scripts/install_chromium.sh
fi
# What the runs of the tests cache (graphs, grids, depth windows) is kept
# in target/, not in the user's cache folder (the tests of the cache set
# their own).
export POSEBENCH_CACHE="$PWD/target/posebench-cache"
echo "test: 1/5 the Python environment (.venv, with PyTorch)" >&2
bash scripts/setup_python.sh --train
echo "test: 2/5 the checks (scripts/lint.sh: rustfmt, clippy, rustdoc, ruff)" >&2
bash scripts/lint.sh
echo "test: 3/5 the Rust tests (cargo test --release)" >&2
cargo test --release
echo "test: 4/5 the posebench6d wheel" >&2
bash scripts/setup_python.sh --package
echo "test: 5/5 the Python package's tests (pytest)" >&2
.venv/bin/python -m pytest -q python/tests
# In CI, the Slurm recipe of docs/slurm.md on a one-node Slurm cluster (root, apt).
if [ "${CI:-}" = "true" ]; then
    bash scripts/slurm_check.sh
fi
