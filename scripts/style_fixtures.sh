#!/usr/bin/env bash
# Regenerates tests/fixtures/styles/: the official BOP toolkit's errors and scores on the synthetic
# datasets of the tless and ycbv styles (posebench synth --style S --seed 3 --images 6), for the
# test that posebench scores them alike (tests/suite/datasets.rs).
# usage: bash scripts/style_fixtures.sh   (needs ../shared/peer/bop_toolkit's Python: BOP_VENV, or
#        it is set up in /tmp/bop-venv; Mesa EGL for VSD)
# Run it again whenever the synthetic dataset's files change on purpose (the test says so).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
toolkit=$root/../shared/peer/bop_toolkit
export BOP_VENV=${BOP_VENV:-/tmp/bop-venv}
[ -x "$BOP_VENV/bin/python" ] || bash "$toolkit/bin/setup.sh" "$BOP_VENV"
cargo build --release --quiet --manifest-path "$root/Cargo.toml"
work=$(mktemp -d); trap 'rm -rf "$work"' EXIT
for style in tless ycbv; do
  out=$root/tests/fixtures/styles/$style
  split=test; [ "$style" = tless ] && split=test_primesense
  "$root/target/release/posebench" synth --style "$style" --seed 3 --images 6 --out "$work/$style"
  rm -rf "$out"; mkdir -p "$out/errors"
  csv=synth_$style-test.csv
  python3 "$root/scripts/perturbed_estimates.py" "$work/$style" "$split" "$out/$csv" --seed 1
  for task in errors bop19 vsd; do
    bash "$toolkit/bin/official.sh" "$task" "$out/$csv" "$work" "$work/official-$task"
  done
  ev=$work/official-errors/eval/synth_$style-test
  vsd=$work/official-vsd/eval/synth_$style-test
  for d in "$ev"/error=* "$vsd"/error=vsd_*; do
    mkdir -p "$out/errors/$(basename "$d")"
    cp "$d"/errors_*.json "$out/errors/$(basename "$d")/"
  done
  python3 - "$work/$style" "$work/official-bop19/eval/synth_$style-test/scores_bop19.json" "$vsd" \
    "$work/official-vsd/ar_vsd" "$out" <<'EOF'
import glob, hashlib, json, os, sys
dataset, bop19, vsd, ar_vsd, out = sys.argv[1:]
# The dataset's files (all but posebench.json, which names the version), as the test hashes them.
h = hashlib.sha256()
for path in sorted(glob.glob(os.path.join(dataset, "**", "*"), recursive=True)):
    rel = os.path.relpath(path, dataset)
    if os.path.isfile(path) and rel != "posebench.json":
        h.update(rel.encode() + b"\0")
        with open(path, "rb") as f:
            h.update(f.read())
with open(os.path.join(out, "dataset.sha256"), "w") as f:
    f.write(h.hexdigest() + "\n")
recalls = {}
for path in glob.glob(os.path.join(vsd, "error=vsd_*", "scores_th=*.json")):
    tau = os.path.basename(os.path.dirname(path)).split("tau=")[1]
    th = os.path.basename(path).split("th=")[1].split("_")[0]
    with open(path) as f:
        recalls.setdefault(tau, {})[th] = json.load(f)["recall"]
with open(bop19) as f:
    scores = json.load(f)
with open(ar_vsd) as f:
    scores["ar_vsd"] = float(f.read())
scores["vsd_recalls"] = recalls
with open(os.path.join(out, "scores.json"), "w") as f:
    json.dump(scores, f, indent=1, sort_keys=True)
    f.write("\n")
EOF
done
echo "wrote $root/tests/fixtures/styles"
