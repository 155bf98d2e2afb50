#!/usr/bin/env bash
# The Slurm recipe of docs/slurm.md, run on Slurm: starts a one-node Slurm cluster on
# this machine (Debian's slurm-wlm and munge, installed with apt if missing,
# configured in a temporary folder, stopped and removed at the end), writes
# that page's job script and submits its job array and merge job exactly
# as it writes them (taken from it), requeues one array task
# in the middle of its run, and checks that the merged run equals the run
# made at once byte for byte (but the times: timings.json and the time
# column of poses.csv; and the journal).
#
# The recipe's inputs are made in a scratch folder: data/lmo is the
# synthetic dataset (posebench synth, 90 images a scene: 16 blocks, so that
# each of the 8 shards has some), model.onnx the shipped network. Needs
# root (apt, and the daemons), the release build and the Python environment
# (scripts/setup_python.sh: ONNX Runtime). Prints the wall time at the end.
set -euo pipefail
cd "$(dirname "$0")/.."
repo=$PWD
started=$(date +%s)
say() { echo "slurm_check: $*" >&2; }

if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
    say "installing Debian's slurm-wlm and munge"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq slurm-wlm munge >/dev/null
fi
cargo build --release --quiet
[ -x .venv/bin/python ] || { say "run bash scripts/setup_python.sh first (ONNX Runtime)"; exit 2; }

tmp=$(mktemp -d /tmp/posebench-slurm.XXXXXX)
pids=()
cleanup() {
    for pid in "${pids[@]}"; do kill "$pid" 2>/dev/null || true; done
    for pid in "${pids[@]}"; do wait "$pid" 2>/dev/null || true; done
    rm -rf "$tmp"
}
trap cleanup EXIT

# munge: its own key and socket in the folder.
mkdir -p "$tmp/munge"
chmod 700 "$tmp/munge"
dd if=/dev/urandom of="$tmp/munge/munge.key" bs=1024 count=1 status=none
chmod 400 "$tmp/munge/munge.key"
munged --force --key-file="$tmp/munge/munge.key" --socket="$tmp/munge/munge.socket" \
    --pid-file="$tmp/munge/munged.pid" --log-file="$tmp/munge/munged.log" \
    --seed-file="$tmp/munge/munged.seed" --foreground 2>>"$tmp/munge/stderr.log" &
pids+=($!)

# Slurm: one node of 16 CPUs (the job script's --cpus-per-task), whatever this
# machine has (config_overrides), so the array's tasks run one after another.
# A requeued job waits cred_expire seconds before it starts again (120 by
# default, half of this check's time): 20 here, ample to launch a job on one
# node.
host=$(hostname -s)
mkdir -p "$tmp/state" "$tmp/spool" "$tmp/log"
port=$((20000 + RANDOM % 20000))
cat > "$tmp/slurm.conf" <<CONF
ClusterName=posebench
SlurmctldHost=$host
SlurmctldPort=$port
SlurmdPort=$((port + 1))
AuthType=auth/munge
AuthInfo=socket=$tmp/munge/munge.socket,cred_expire=20
CredType=cred/munge
SlurmUser=root
SlurmdUser=root
StateSaveLocation=$tmp/state
SlurmdSpoolDir=$tmp/spool
SlurmctldPidFile=$tmp/slurmctld.pid
SlurmdPidFile=$tmp/slurmd.pid
SlurmctldLogFile=$tmp/log/slurmctld.log
SlurmdLogFile=$tmp/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
SwitchType=switch/none
MpiDefault=none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SlurmdParameters=config_overrides
ReturnToService=2
JobRequeue=1
NodeName=$host CPUs=16 State=UNKNOWN
PartitionName=check Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF="$tmp/slurm.conf"
slurmctld -D -f "$SLURM_CONF" 2>>"$tmp/log/slurmctld.stderr" &
pids+=($!)
slurmd -D -f "$SLURM_CONF" 2>>"$tmp/log/slurmd.stderr" &
pids+=($!)
for _ in $(seq 60); do
    sinfo -h -o %t 2>/dev/null | grep -q idle && break
    sleep 1
done
sinfo -h -o %t | grep -q idle || { say "the node did not come up"; cat "$tmp/log/"*.log >&2; exit 1; }
say "a one-node cluster is up ($(sinfo -h -o '%N %c CPUs %t'))"

# The recipe's inputs, in a scratch folder; posebench on PATH.
work="$tmp/work"
mkdir -p "$work/data" "$tmp/bin"
ln -s "$repo/target/release/posebench" "$tmp/bin/posebench"
export PATH="$tmp/bin:$PATH"
cd "$work"
posebench synth --out data/lmo --images 90 >/dev/null
ln -s "$repo/data/models/pkvnet-synth.onnx" model.onnx

# The job script and the submission, as docs/slurm.md writes them.
awk '/^\*\*Slurm\.\*\*/ {found = 1} found && /^```sh skip: a job script/ {inside = 1; next}
     inside && /^```$/ {exit} inside {print}' "$repo/docs/slurm.md" > shards.sbatch
awk '/^\*\*Slurm\.\*\*/ {found = 1} found && /^```sh skip: needs a Slurm cluster/ {inside = 1; next}
     inside && /^```$/ {exit} inside {print}' "$repo/docs/slurm.md" > submit.sh
grep -q -- "--array=1-8" submit.sh && grep -q "posebench run-eval" shards.sbatch ||
    { say "the Slurm blocks of docs/slurm.md were not found"; exit 1; }
say "submitting the job array and merge job of docs/slurm.md"
bash submit.sh
array=$(squeue -h -o '%F' -n posebench-lmo | head -1)

# Requeue task 3 in the middle of its run: the requeued task resumes from
# what its journal holds (--resume), or starts again if it holds nothing.
requeued=""
for _ in $(seq 3000); do
    state=$(squeue -h -j "${array}_3" -o %T 2>/dev/null || true)
    if [ "$state" = RUNNING ]; then
        sleep 0.3
        journal=results/lmo-shards/3/run.journal
        held=$( [ -f "$journal" ] && stat -c %s "$journal" || echo 0)
        scontrol requeue "${array}_3"
        requeued=yes
        say "requeued task 3 in the middle of its run (its journal held $held bytes)"
        break
    fi
    [ -f results/lmo-shards/3/summary.json ] && break
    sleep 0.1
done
[ -n "$requeued" ] || { say "task 3 ended before it could be requeued"; exit 1; }

# Wait for the merge job (the last job of the queue) to end.
for _ in $(seq 3600); do
    [ -z "$(squeue -h)" ] && break
    sleep 0.5
done
[ -z "$(squeue -h)" ] || { say "jobs still queued: $(squeue -h)"; exit 1; }
[ -f results/lmo/summary.json ] || { say "the merge job wrote no run"; cat slurm-*.out >&2 || true; exit 1; }
restarts=$(scontrol show job "${array}_3" 2>/dev/null | grep -o 'Restarts=[0-9]*' || true)
[ "$restarts" = Restarts=1 ] || { say "task 3 was not run again after its requeue ($restarts)"; exit 1; }
say "every task completed, task 3 after its requeue ($restarts), and the merge job ran after them"

# The run made at once, and the comparison.
posebench run-eval --dataset data/lmo --backend onnx:model.onnx --out results/lmo-whole >/dev/null
compared=0
for f in results/lmo-whole/*; do
    name=$(basename "$f")
    case "$name" in
        timings.json | run.journal) continue ;;
        poses.csv) # its last column is each image's time
            cmp -s <(cut -d, -f1-6 "$f") <(cut -d, -f1-6 "results/lmo/$name") ||
                { say "results/lmo/$name differs from the run made at once (but the times)"; exit 1; } ;;
        *) cmp -s "$f" "results/lmo/$name" ||
                { say "results/lmo/$name differs from the run made at once"; exit 1; } ;;
    esac
    compared=$((compared + 1))
done
[ "$compared" -ge 5 ] || { say "only $compared files compared"; exit 1; }
say "the merged run equals the run made at once: $compared files byte for byte (but the times: timings.json, poses.csv's time column)"
say "passed in $(( $(date +%s) - started )) s"
