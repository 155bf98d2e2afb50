#!/usr/bin/env bash
# The demo on a fresh machine: the project's Python environment (.venv, from
# PyPI: numpy, onnxruntime, onnx; not the Python package, which the demo
# does not use), the release build, then `posebench demo` (the synthetic
# dataset is made in results/demo/ if missing). Arguments are passed to
# `posebench demo`. Each step says what it does on stderr, and no step is
# silent for more than 20 s (cargo's progress, or a line every 20 s in a log).
set -euo pipefail
cd "$(dirname "$0")/.."
# In a terminal pip, cargo and posebench show progress bars; in a log, a line
# every 20 s.
source scripts/ticker.sh
[ -t 2 ] || start_ticker "demo: still running"
trap stop_ticker EXIT
echo "demo: 1/3 the Python environment (.venv)" >&2
bash scripts/setup_python.sh
bash scripts/release_build.sh "demo: 2/3"
echo "demo: 3/3 posebench demo" >&2
target/release/posebench demo "$@"
