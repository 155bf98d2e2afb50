#!/usr/bin/env bash
# Fuzzes posebench's readers: each target for SECONDS (default 600).
#
#   bash scripts/fuzz.sh [SECONDS] [TARGET...]
#
# Targets (default: all): ply obj bop_json linemod_yaml results_csv png
# keypoints_json run_files journal targets segnet_label published (cargo fuzz /
# libFuzzer, `fuzz/`) and npz (the
# training script's samples loader, with atheris).
#
# Seeds come from fuzz/corpus/TARGET (read only); what the fuzzer learns goes
# to fuzz/work/corpus/TARGET, its log to fuzz/work/logs/TARGET.log, and a
# finding to fuzz/artifacts/TARGET/ (all ignored by git). A finding stops
# the script with exit 1: add the input to fuzz/regressions/TARGET/ with a
# fix, and tests/suite/fuzz_corpus.rs replays it from then on.
#
# cargo fuzz needs nightly compiler flags (-Zsanitizer); with the one stable
# toolchain of a plain rustup install, RUSTC_BOOTSTRAP=1 allows them.
set -euo pipefail
cd "$(dirname "$0")/.."

seconds="${1:-600}"
shift || true
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
    targets=(ply obj bop_json linemod_yaml results_csv png keypoints_json run_files journal targets segnet_label published npz)
fi

command -v cargo-fuzz > /dev/null || cargo install cargo-fuzz --locked
mkdir -p fuzz/work/logs

for target in "${targets[@]}"; do
    corpus="fuzz/work/corpus/$target"
    log="fuzz/work/logs/$target.log"
    mkdir -p "$corpus"
    echo "== $target: ${seconds} s (log: $log)"
    if [ "$target" = npz ]; then
        bash scripts/setup_python.sh --train > /dev/null
        .venv/bin/python -m pip install --quiet atheris==2.3.0
        status=0
        .venv/bin/python fuzz/npz/fuzz_samples.py "$corpus" fuzz/corpus/npz \
            -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 \
            -malloc_limit_mb=1024 -print_final_stats=1 > "$log" 2>&1 || status=$?
    else
        status=0
        # -malloc_limit_mb catches one allocation sized from a header field;
        # -timeout catches a hang on one input.
        RUSTC_BOOTSTRAP=1 cargo fuzz run "$target" "$corpus" "fuzz/corpus/$target" -- \
            -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 \
            -malloc_limit_mb=512 -print_final_stats=1 > "$log" 2>&1 || status=$?
    fi
    grep -E "^(Done|stat::number_of_executed_units|stat::peak_rss_mb)" "$log" || true
    if [ "$status" -ne 0 ]; then
        echo "$target: finding (exit $status); see $log and fuzz/artifacts/$target/" >&2
        tail -n 40 "$log" >&2
        exit 1
    fi
done
