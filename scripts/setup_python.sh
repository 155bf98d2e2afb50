#!/usr/bin/env bash
# Creates the project's Python environment in .venv (from PyPI only).
#   bash scripts/setup_python.sh          numpy, onnxruntime, onnx, ruff (requirements.txt):
#                                         what run-eval's onnx backend and the tests need;
#                                         and the project's package pkvnet (scripts/pyproject.toml)
#   bash scripts/setup_python.sh --train  also PyTorch (requirements-train.txt) for
#                                         scripts/train.py; about 5 GB, mostly CUDA libraries
# Safe to run again: it only installs what is missing.
set -euo pipefail
cd "$(dirname "$0")/.."
requirements=scripts/requirements.txt
case "${1:-}" in
    "") ;;
    --train) requirements=scripts/requirements-train.txt ;;
    *) echo "usage: bash scripts/setup_python.sh [--train]" >&2; exit 2 ;;
esac
python="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
    "$python" -m venv .venv
fi
.venv/bin/python -m pip install --quiet --disable-pip-version-check -r "$requirements"
# The project's own package (scripts/pkvnet), editable: the scripts import it.
.venv/bin/python -m pip install --quiet --disable-pip-version-check --no-deps -e scripts
