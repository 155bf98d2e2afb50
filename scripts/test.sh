#!/usr/bin/env bash
# The test suite: the Python environment the tests use (numpy reads the
# .npz samples, onnxruntime runs the ONNX models, PyTorch runs the training
# smoke test, ruff lints the Python), the checks before the tests
# (scripts/lint.sh: formatting, clippy, docs, ruff), then every Rust test in
# release mode and the Python package's tests (pytest).
set -euo pipefail
cd "$(dirname "$0")/.."
# In CI the HTML report test must run: Debian's Chromium (apt) if missing.
# Elsewhere that test is skipped with a note when Chromium is absent.
if [ "${CI:-}" = "true" ]; then
    bash scripts/install_chromium.sh
fi
bash scripts/setup_python.sh --train
bash scripts/lint.sh
cargo test --release
.venv/bin/python -m pytest -q python/tests
# In CI, the README's Slurm recipe on a one-node Slurm cluster (root, apt).
if [ "${CI:-}" = "true" ]; then
    bash scripts/slurm_check.sh
fi
