#!/usr/bin/env bash
# Puts `posebench` on PATH: builds the release binary (unless --no-build) and
# links PREFIX/bin/posebench (default PREFIX: ~/.local) to it. The link
# keeps the binary in this checkout, so it still finds what ships beside it:
# ONNX Runtime in .venv (scripts/setup_python.sh) and data/models/.
#
#   bash scripts/install.sh [--prefix DIR] [--no-build | --binary FILE]
#
# --binary links FILE instead of target/release/posebench (the tests link
# the binary that cargo test built).
set -euo pipefail
cd "$(dirname "$0")/.."
prefix="${HOME}/.local"
build=1
binary="$(pwd)/target/release/posebench"
while [ $# -gt 0 ]; do
    case "$1" in
        --prefix) prefix="$2"; shift 2 ;;
        --no-build) build=0; shift ;;
        --binary) binary="$(cd "$(dirname "$2")" && pwd)/$(basename "$2")"; build=0; shift 2 ;;
        *) echo "usage: bash scripts/install.sh [--prefix DIR] [--no-build | --binary FILE]" >&2; exit 2 ;;
    esac
done
if [ "$build" -eq 1 ]; then
    bash scripts/release_build.sh "install:"
fi
if [ ! -x "$binary" ]; then
    echo "install: $binary is missing: run without --no-build" >&2
    exit 1
fi
mkdir -p "$prefix/bin"
ln -sf "$binary" "$prefix/bin/posebench"
echo "install: $prefix/bin/posebench -> $binary" >&2
case ":$PATH:" in
    *":$prefix/bin:"*) ;;
    *) echo "install: $prefix/bin is not on PATH; add it: export PATH=\"$prefix/bin:\$PATH\"" >&2 ;;
esac
