#!/usr/bin/env bash
# The demo on a fresh machine: the project's Python environment (.venv, from
# PyPI: numpy, onnxruntime, onnx), the release build, then `posebench demo`
# (the synthetic dataset is made in results/demo/ if missing). Arguments are
# passed to `posebench demo`. Each step says what it does on stderr, and the
# build shows cargo's progress.
set -euo pipefail
cd "$(dirname "$0")/.."
echo "demo: 1/3 the Python environment (.venv)" >&2
bash scripts/setup_python.sh
bash scripts/release_build.sh "demo: 2/3"
echo "demo: 3/3 posebench demo" >&2
target/release/posebench demo "$@"
