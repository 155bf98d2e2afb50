#!/usr/bin/env bash
# The demo on a fresh machine: the project's Python environment (.venv, from
# PyPI: numpy, onnxruntime, onnx), the release build, then `posebench demo`
# (the synthetic dataset is made in results/demo/ if missing). Arguments are
# passed to `posebench demo`.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup_python.sh
cargo run --release --quiet -- demo "$@"
