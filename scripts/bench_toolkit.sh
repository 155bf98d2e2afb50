#!/usr/bin/env bash
# Times the official BOP toolkit (../shared/peer/bop_toolkit) and posebench
# side by side, alternating, on the shared LM-O files, and prints each ratio.
#
#   bash scripts/bench_toolkit.sh [ROUNDS] [TASK...]
#
# ROUNDS (default 3) rounds of each TASK (default: errors vsd bop24), each
# round the toolkit then posebench:
#   errors  the toolkit's five error types (ad, add, adi, mssd, mspd;
#           official.sh errors) against posebench's whole run-eval of the
#           MegaPose file (every error and score, the run directory written)
#   vsd     the toolkit's VSD errors and its 100 AR_VSD scoring runs
#           (official.sh vsd) against posebench's whole run-eval with VSD,
#           on a dataset folder holding the shared rendered depth
#   bop24   eval_bop24_pose.py (official.sh bop24) against run-eval
#           --task detection, on the 20,000 estimates of
#           scripts/detection_files.py scale; the scores_bop24.json of both
#           compared byte for byte each round
#   tless   the toolkit's five error types and VSD with its 100 AR_VSD
#           scoring runs (official.sh errors, then vsd) against posebench's
#           whole run-eval, on a T-LESS-style synthetic test set of 1,000
#           images (synth --style tless --seed 7 --images 500, 720 x 540)
#           and scripts/perturbed_estimates.py --seed 2 on it (not a
#           default task: the toolkit takes minutes a round)
# It prints every time, the best and the median of each side and the ratios
# of the medians and of the bests. posebench's cache (POSEBENCH_CACHE: the
# models' Delaunay graphs and Voronoi grids, the ground truths' depth
# windows) is a folder of each task, empty at its start: each task's first
# posebench round fills it, as a user's first run on a dataset does, and
# the later rounds read it, as the user's next runs do. The toolkit's
# Python is set up once in BOP_VENV (default: a folder under the temporary
# directory).
set -euo pipefail
cd "$(dirname "$0")/.."

rounds="${1:-3}"
shift || true
tasks=("$@")
[ ${#tasks[@]} -gt 0 ] || tasks=(errors vsd bop24)
shared=../shared
toolkit=$shared/peer/bop_toolkit
megapose=$shared/peer/bop_toolkit_lmo/cnos-fastsammegapose_lmo-test_16ab01bd-f020-4194-9750-d42fc7f875d2.csv
venv="${BOP_VENV:-${TMPDIR:-/tmp}/posebench-bop-venv}"
[ -d "$shared/lmo" ] || { echo "bench_toolkit: $shared/lmo not found" >&2; exit 2; }

echo "bench_toolkit: the toolkit's Python in $venv" >&2
[ -x "$venv/bin/python" ] || bash "$toolkit/bin/setup.sh" "$venv" >&2
echo "bench_toolkit: building posebench (release)" >&2
cargo build --release --quiet
posebench="$PWD/target/release/posebench"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT

# LM-O with the shared rendered depth, for VSD (links, nothing copied).
depth_dataset() {
    local d=$work/vsd/lmo
    mkdir -p "$d/test/000002"
    for f in "$shared"/lmo/*; do
        [ "$(basename "$f")" = test ] || ln -s "$(realpath "$f")" "$d/$(basename "$f")"
    done
    for f in "$shared"/lmo/test/000002/*; do
        ln -s "$(realpath "$f")" "$d/test/000002/$(basename "$f")"
    done
    ln -s "$(realpath "$shared/peer/bop_toolkit_lmo/rendered_depth/depth")" "$d/test/000002/depth"
    echo "$work/vsd"
}

# Seconds of a command, its output to a log.
seconds() {
    local log=$1
    shift
    local start end
    start=$(date +%s.%N)
    "$@" > "$log" 2>&1
    end=$(date +%s.%N)
    echo "$end - $start" | bc
}

# "best median" of the numbers given.
stats() {
    python3 -c 'import statistics, sys; v = sorted(map(float, sys.argv[1:])); print(f"{v[0]:.3f} {statistics.median(v):.3f}")' "$@"
}

for task in "${tasks[@]}"; do
    export POSEBENCH_CACHE="$work/cache-$task"
    case $task in
        errors)
            csv=$megapose datasets=$shared
            run_posebench() { "$posebench" run-eval --dataset "$shared/lmo" --backend "poses:$csv" --out "$work/pb-$task"; } ;;
        vsd)
            csv=$megapose datasets=$(depth_dataset)
            run_posebench() { "$posebench" run-eval --dataset "$datasets/lmo" --backend "poses:$csv" --out "$work/pb-$task"; } ;;
        bop24)
            csv=$work/scale_lmo-test.csv datasets=$shared
            python3 scripts/detection_files.py scale "$shared/lmo" "$csv" --base "$megapose" >&2
            run_posebench() { "$posebench" run-eval --task detection --bop-layout --dataset "$shared/lmo" --backend "poses:$csv" --out "$work/pb-$task"; } ;;
        tless)
            csv=$work/synth_tless-test.csv datasets=$work/styles
            "$posebench" synth --style tless --seed 7 --images 500 --out "$datasets/tless" >&2
            python3 scripts/perturbed_estimates.py "$datasets/tless" test_primesense "$csv" --seed 2 >&2
            run_posebench() { "$posebench" run-eval --dataset "$datasets/tless" --backend "poses:$csv" --out "$work/pb-$task"; } ;;
        *) echo "bench_toolkit: unknown task $task (errors, vsd, bop24, tless)" >&2; exit 2 ;;
    esac
    # The toolkit's seconds for the task (tless: its errors and its VSD).
    run_toolkit() {
        local parts=("$task") total=0
        [ "$task" = tless ] && parts=(errors vsd)
        for part in "${parts[@]}"; do
            BOP_VENV=$venv bash "$toolkit/bin/official.sh" "$part" "$csv" "$datasets" "$work/tk-$task" > "$work/tk.log" 2>&1 \
                || { echo "bench_toolkit: the toolkit failed on $task: $(tail -3 "$work/tk.log")" >&2; exit 1; }
            total=$(echo "$total + $(cat "$work/tk-$task/seconds")" | bc)
        done
        echo "$total"
    }
    toolkit_times=() posebench_times=()
    for round in $(seq "$rounds"); do
        toolkit_times+=("$(run_toolkit)")
        posebench_times+=("$(seconds "$work/pb.log" run_posebench)")
        if [ "$task" = bop24 ]; then
            name=$(basename "$csv" .csv)
            cmp -s "$work/pb-$task/$name/scores_bop24.json" "$work/tk-$task/eval/$name/scores_bop24.json" \
                || { echo "bench_toolkit: scores_bop24.json differs in round $round" >&2; exit 1; }
        fi
        echo "$task round $round: toolkit ${toolkit_times[-1]} s, posebench ${posebench_times[-1]} s" >&2
    done
    read -r tk_best tk_median <<< "$(stats "${toolkit_times[@]}")"
    read -r pb_best pb_median <<< "$(stats "${posebench_times[@]}")"
    ratio=$(python3 -c "print(f'{$tk_median / $pb_median:.1f}x median, {$tk_best / $pb_best:.1f}x best')")
    echo "$task: toolkit best $tk_best s, median $tk_median s; posebench best $pb_best s, median $pb_median s; $ratio"
done
