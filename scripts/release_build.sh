#!/usr/bin/env bash
# The release build that demo.sh and install.sh run, with cargo's line per
# crate. The first build compiles every dependency (about two and a half
# minutes on 2 cores); where stderr is not a terminal (no cargo progress bar)
# a line every 20 s says the build is still going, so a log never falls
# silent for long.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/ticker.sh
step="${1:-build:}"
echo "$step the release build (the first one compiles every dependency: about 2.5 minutes on 2 cores)" >&2
if [ ! -t 2 ]; then
    start_ticker "$step still building"
fi
status=0
# The manifest by its real path: a checkout whose files are links to this
# one (the README test's) shares its build instead of compiling it again.
cargo build --release --manifest-path "$(realpath Cargo.toml)" || status=$?
stop_ticker
exit "$status"
