#!/usr/bin/env bash
# The checks that come before the tests: Rust formatting, clippy with
# warnings denied, the documentation with warnings denied, and ruff on the
# Python code (its environment made first, as the test command makes it).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo fmt --check
cargo clippy --all-targets -- -D warnings
RUSTDOCFLAGS="-D warnings" cargo doc --no-deps --quiet
bash scripts/setup_python.sh
.venv/bin/ruff check --config scripts/pyproject.toml scripts fuzz/npz
