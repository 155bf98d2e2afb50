#!/usr/bin/env bash
# The test suite: the Python environment the tests use (numpy reads the
# .npz samples, onnxruntime runs the ONNX models, PyTorch runs the training
# smoke test, ruff lints the Python), the checks before the tests
# (scripts/lint.sh: formatting, clippy, docs, ruff), then every Rust test in
# release mode.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup_python.sh --train
bash scripts/lint.sh
cargo test --release
