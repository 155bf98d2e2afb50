#!/usr/bin/env bash
# The checks that come before the tests (scripts/test.sh runs them): Rust
# formatting, clippy with warnings denied, the documentation with warnings
# denied, and ruff on the Python code (from the project's environment, made
# by scripts/setup_python.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo fmt --check
PYO3_PYTHON="${PYO3_PYTHON:-python3}" cargo clippy --workspace --all-targets -- -D warnings
RUSTDOCFLAGS="-D warnings" cargo doc --no-deps --quiet
if [ ! -x .venv/bin/ruff ]; then
    echo "lint: .venv/bin/ruff is missing: run bash scripts/setup_python.sh" >&2
    exit 2
fi
.venv/bin/ruff check --config scripts/pyproject.toml scripts fuzz/npz python
