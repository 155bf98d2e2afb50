#!/usr/bin/env bash
# Creates the project's Python environment in .venv (from PyPI only).
#   bash scripts/setup_python.sh            numpy, onnxruntime, onnx, scipy, pyyaml, ruff,
#                                           maturin, pytest (requirements.txt): what run-eval's
#                                           onnx backend, the demo and the tests need, and the
#                                           project's package pkvnet (scripts/pyproject.toml)
#   bash scripts/setup_python.sh --train    also PyTorch (requirements-train.txt) for
#                                           scripts/train.py; about 5 GB, mostly CUDA libraries
#   bash scripts/setup_python.sh --package  also the posebench6d Python package: its abi3
#                                           wheel built from python/ by `pip wheel` (maturin,
#                                           cargo release) into target/wheels, installed
# The options combine (the test command gives both). Safe to run again: it
# only installs what is missing. No step is silent for more than 20 s.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/ticker.sh
requirements=scripts/requirements.txt
package=false
for option in "$@"; do
    case "$option" in
        --train) requirements=scripts/requirements-train.txt ;;
        --package) package=true ;;
        *) echo "usage: bash scripts/setup_python.sh [--train] [--package]" >&2; exit 2 ;;
    esac
done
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
# pip's progress bar shows only in a terminal; in a log, a download of a
# large wheel (PyTorch's) would be silent for minutes.
[ -t 2 ] || start_ticker "setup_python: pip is still installing $requirements"
.venv/bin/python -m pip install "${quiet[@]}" --disable-pip-version-check -r "$requirements"
stop_ticker
# The project's own package (scripts/pkvnet), editable: the scripts import it.
# An editable install reads the files in place, so it is made once: a second
# run leaves it alone (reinstalling would break a Python using it meanwhile).
installed="$(.venv/bin/python -c "import importlib.util, os
spec = importlib.util.find_spec('pkvnet')
print(os.path.realpath(spec.origin) if spec else '')")"
if [ "$installed" != "$(realpath scripts/pkvnet/__init__.py)" ]; then
    .venv/bin/python -m pip install --quiet --disable-pip-version-check --no-deps -e scripts
fi
# The posebench6d package (python/: the crate's PyO3 bindings), built as one
# abi3 wheel by `pip wheel` with maturin from .venv (cargo, release, in the
# workspace's target/ that the release build and the tests share: after
# them it compiles only the bindings) and installed into .venv. The
# interpreter by its real path, so that a checkout whose files are links to
# this one shares its build.
if [ "$package" = true ]; then
    echo "setup_python: building the posebench6d wheel (pip wheel ./python; the first build compiles the crates in release, minutes)" >&2
    start_ticker "setup_python: still building the posebench6d wheel"
    status=0
    # (maturin's build backend runs the maturin of PATH: .venv's.)
    PATH="$(realpath .venv)/bin:$PATH" PYO3_PYTHON="$(realpath .venv)/bin/python" \
        .venv/bin/python -m pip wheel --quiet \
        --disable-pip-version-check --no-deps --no-build-isolation \
        --wheel-dir target/wheels "$(realpath python)" || status=$?
    stop_ticker
    [ "$status" = 0 ] || exit "$status"
    .venv/bin/python -m pip install --quiet --disable-pip-version-check --no-deps --force-reinstall \
        target/wheels/posebench6d-0.1.0-cp39-abi3-*.whl
fi
echo "setup_python: .venv is ready" >&2
