#!/usr/bin/env bash
# Checks that a change leaves posebench's results unchanged: records a set of
# run directories with one build, then the same runs with another, and
# compares them byte for byte (all files but timings.json and run.journal,
# which measure time and hold the run's settings).
#
#   bash scripts/same_outputs.sh record DIR    the runs of the current checkout into DIR
#                                              (POSEBENCH_BIN=FILE: of that binary instead)
#   bash scripts/same_outputs.sh compare A B   every file of A equals B's (exit 1 if not)
#
# The runs: MegaPose's LM-O estimates (../shared/peer) under the bop and the
# densefusion protocols; the oracle with noise and ICP on the synthetic
# dataset; the shipped network on its lm-style and lmo-style scenes. Then
# compare-methods over them in every format (tables, report.json, the page,
# its plots and galleries; a results file scored on LM-O; a re-score under
# another protocol; an ablation) and visualize of a run. The synthetic
# dataset is made once under target/same-outputs/ so that every recording
# reads it at the same path (summary.json names it); compare-methods and
# visualize run inside DIR, so that the run paths they print are the same
# in every recording.
#
# With --ignore-new-fields, `compare` first drops what B has and A lacks
# (JSON keys and CSV columns), for a change that only adds outputs.
set -euo pipefail
cd "$(dirname "$0")/.."

usage() {
    echo "usage: bash scripts/same_outputs.sh record DIR | compare [--ignore-new-fields] A B" >&2
    exit 2
}

record() {
    local out="$1"
    local target="${CARGO_TARGET_DIR:-target}"
    local bin="${POSEBENCH_BIN:-}"
    if [ -z "$bin" ]; then
        cargo build --release --quiet
        bin="$target/release/posebench"
    fi
    local shared=../shared
    local megapose
    megapose=$(ls "$shared"/peer/bop_toolkit_lmo/cnos-fastsammegapose_lmo-test_*.csv)
    local synth="$target/same-outputs/synthetic"
    if [ ! -f "$synth/posebench.json" ]; then
        mkdir -p "$target/same-outputs"
        "$bin" synth --out "$synth" > /dev/null
    fi
    mkdir -p "$out"
    for protocol in bop densefusion; do
        "$bin" run-eval --dataset "$shared/lmo" --backend "poses:$megapose" \
            --protocol "$protocol" --out "$out/megapose-$protocol" > /dev/null
    done
    "$bin" run-eval --dataset "$synth" --backend oracle:sigma_deg=3,outliers=0.1,seed=1 \
        --refine icp --omit-times --out "$out/oracle-icp" > /dev/null
    "$bin" run-eval --dataset "$synth" --backend onnx:data/models/pkvnet-synth.onnx \
        --scenes 1 --dataset-kind lm --omit-times --out "$out/network-lm" > /dev/null
    "$bin" run-eval --dataset "$synth" --backend onnx:data/models/pkvnet-synth.onnx \
        --scenes 2 --dataset-kind lmo --omit-times --out "$out/network-lmo" > /dev/null
    local abs_bin abs_shared abs_megapose abs_synth
    abs_bin=$(realpath "$bin")
    abs_synth=$(realpath "$synth")
    abs_shared=$(realpath "$shared")
    abs_megapose=$(realpath "$megapose")
    (
        cd "$out"
        "$abs_bin" compare-methods --run network-lm=network-lm --run network-lmo=network-lmo \
            --dataset "$abs_synth" --out compare-synthetic > /dev/null 2>&1
        "$abs_bin" compare-methods --dataset "$abs_shared/lmo" --run MegaPose="$abs_megapose" \
            --run megapose-dir=megapose-bop --out compare-lmo > /dev/null 2>&1
        "$abs_bin" compare-methods --rescore --protocol densefusion --run megapose=megapose-bop \
            --run densefusion=megapose-densefusion --out compare-rescore > /dev/null 2>&1
        "$abs_bin" compare-methods --ablation "w/o refine=network-lmo" --ablation icp=oracle-icp \
            --allow-mixed --metric adi --dataset "$abs_synth" --out compare-ablation > /dev/null 2>&1
        "$abs_bin" visualize --run network-lmo --dataset "$abs_synth" --select worst:2 \
            --out visualize-lmo > /dev/null
    )
    echo "recorded $(find "$out" -type f | wc -l) files in $out"
}

compare() {
    local ignore_new=0
    if [ "${1:-}" = "--ignore-new-fields" ]; then
        ignore_new=1
        shift
    fi
    [ $# -eq 2 ] || usage
    local python=python3
    [ -x .venv/bin/python ] && python=.venv/bin/python
    "$python" - "$1" "$2" "$ignore_new" <<'EOF'
import csv, io, json, pathlib, sys

a_root, b_root, ignore_new = pathlib.Path(sys.argv[1]), pathlib.Path(sys.argv[2]), sys.argv[3] == "1"
SKIPPED = {"timings.json", "run.journal"}

def files(root):
    return {p.relative_to(root) for p in root.rglob("*") if p.is_file() and p.name not in SKIPPED}

def drop_new_json(a, b):
    if isinstance(a, dict) and isinstance(b, dict):
        return {k: drop_new_json(a[k], v) for k, v in b.items() if k in a}
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        return [drop_new_json(x, y) for x, y in zip(a, b)]
    return b

def drop_new_csv(a_text, b_text):
    a_cols = next(csv.reader(io.StringIO(a_text)), [])
    rows = list(csv.reader(io.StringIO(b_text)))
    keep = [i for i, c in enumerate(rows[0]) if c in a_cols] if rows else []
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    for row in rows:
        writer.writerow([row[i] for i in keep])
    return out.getvalue()

a_files, b_files = files(a_root), files(b_root)
bad = []
for missing in sorted(a_files ^ b_files):
    bad.append(f"{missing}: only in {'the first' if missing in a_files else 'the second'}")
for rel in sorted(a_files & b_files):
    a, b = (a_root / rel).read_bytes(), (b_root / rel).read_bytes()
    if a == b:
        continue
    if ignore_new and rel.suffix == ".json":
        if json.loads(a) == drop_new_json(json.loads(a), json.loads(b)):
            continue
    if ignore_new and rel.suffix == ".csv":
        if a.decode() == drop_new_csv(a.decode(), b.decode()):
            continue
    bad.append(f"{rel}: differs")
if bad:
    print("\n".join(bad))
    sys.exit(1)
print(f"{len(a_files)} files equal" + (" (new fields aside)" if ignore_new else ""))
EOF
}

case "${1:-}" in
    record) [ $# -eq 2 ] || usage; record "$2" ;;
    compare) shift; compare "$@" ;;
    *) usage ;;
esac
