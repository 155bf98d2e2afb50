#!/usr/bin/env bash
# Creates the project's Python environment in .venv (from PyPI only).
#   bash scripts/setup_python.sh          numpy, onnxruntime, onnx, ruff, maturin, pytest
#                                         (requirements.txt): what run-eval's onnx backend and
#                                         the tests need; the project's package pkvnet
#                                         (scripts/pyproject.toml); and the posebench package
#                                         built from python/ (PyO3, maturin)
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
# A first run (minutes, downloads) shows pip's line per package; a run with
# nothing to install stays quiet.
quiet=(--quiet)
if .venv/bin/python -m pip install --disable-pip-version-check --dry-run \
    -r "$requirements" 2>/dev/null | grep -q "Would install"; then
    case "$requirements" in
        *train*) echo "setup_python: installing $requirements into .venv (PyTorch: about 5 GB and 2 to 3 minutes the first time)" >&2 ;;
        *) echo "setup_python: installing $requirements into .venv (about 500 MB and under a minute the first time)" >&2 ;;
    esac
    quiet=()
fi
.venv/bin/python -m pip install "${quiet[@]}" --disable-pip-version-check -r "$requirements"
# The project's own package (scripts/pkvnet), editable: the scripts import it.
# An editable install reads the files in place, so it is made once: a second
# run leaves it alone (reinstalling would break a Python using it meanwhile).
installed="$(.venv/bin/python -c "import importlib.util, os
spec = importlib.util.find_spec('pkvnet')
print(os.path.realpath(spec.origin) if spec else '')")"
if [ "$installed" != "$(realpath scripts/pkvnet/__init__.py)" ]; then
    .venv/bin/python -m pip install --quiet --disable-pip-version-check --no-deps -e scripts
fi
# The posebench package (python/: the crate's PyO3 bindings), built as one
# abi3 wheel by maturin (cargo, release; nothing to do when unchanged) and
# installed into .venv. The manifest and interpreter by their real paths, so
# that a checkout whose files are links to this one shares its build.
PYO3_PYTHON="$(realpath .venv)/bin/python" .venv/bin/maturin build --release --quiet \
    --manifest-path "$(realpath python/Cargo.toml)" --out target/wheels >&2
.venv/bin/python -m pip install --quiet --disable-pip-version-check --no-deps --force-reinstall \
    target/wheels/posebench-0.1.0-cp39-abi3-*.whl
echo "setup_python: .venv is ready" >&2
