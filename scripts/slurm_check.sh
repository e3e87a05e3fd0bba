#!/usr/bin/env bash
# Checks the Slurm steps of docs/sweep.md on a local single-node Slurm (Debian's
# slurm-wlm 22.05 + munge). Run by hand, as root, from anywhere:
#
#     scripts/slurm_check.sh            # needs `mptrack` on the PATH, or MPTRACK=/path/to/it
#
# It is NOT part of the test command (scripts/test.sh): it needs root, a Slurm install and
# a few minutes, and it starts daemons.
#
#   1. The cluster: if `scontrol ping` answers, that cluster is used as it is. Otherwise
#      (slurm-wlm and munge installed: `apt-get install -y slurm-wlm munge`) it writes a
#      single-node /etc/slurm/slurm.conf for this machine from `slurmd -C` (only if there
#      is no slurm.conf, or the one there was written by this script), and starts munged,
#      slurmctld and slurmd. Everything listens and talks on this host only (127.0.0.1).
#      Daemons started here are stopped at the end unless KEEP_SLURM=1.
#   2. The documented steps, literally: the blocks of docs/sweep.md marked
#      `<!-- slurm_check: ... -->` are extracted, and only the seed range and the array
#      size are made small (1..20 in 4 shards). The merged runs.csv is compared with the
#      unsharded sweep's (all but the timing column realtime_factor).
#   3. A cancelled shard and a failed shard: the merge must end at once, FAILED, with
#      `missing shards: i/4` in its log; then the documented recovery (rerun one index,
#      then merge) must give the full merge.
#
# Every wait is bounded (WAIT seconds per job, default 300); the script never hangs.
# Work files go to a fresh temporary folder (kept, printed at the end).
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
DOC=$ROOT/docs/sweep.md
WAIT=${WAIT:-300}
SHARDS=4
SEEDS=1..20
CONF=/etc/slurm/slurm.conf
MARK="# written by mptrack scripts/slurm_check.sh"
STARTED=()

if [ -n "${MPTRACK:-}" ]; then
    PATH=$(cd "$(dirname "$MPTRACK")" && pwd):$PATH
fi
command -v mptrack >/dev/null || { echo "mptrack is not on the PATH (set MPTRACK=...)" >&2; exit 1; }
export PATH

fail() {
    echo "FAIL: $*" >&2
    exit 1
}

# stops the daemons started here, the last started first, each by the pid in its pid
# file, and waits (at most 20 s each) for it to exit
stop_daemons() {
    [ "${KEEP_SLURM:-0}" = 1 ] && return 0
    local i d pidfile pid
    for ((i = ${#STARTED[@]} - 1; i >= 0; i--)); do
        d=${STARTED[i]}
        case $d in
            slurmd) pidfile=/run/slurmd.pid ;;
            slurmctld) pidfile=/run/slurmctld.pid ;;
            munged) pidfile=/run/munge/munged.pid ;;
        esac
        [ -f "$pidfile" ] || continue
        pid=$(cat "$pidfile")
        kill "$pid" 2>/dev/null || continue
        if wait_for "! kill -0 $pid || grep -q '^State:.*Z' /proc/$pid/status" 20; then
            echo "stopped $d (pid $pid)"
        else
            echo "$d (pid $pid) is still running 20 s after SIGTERM" >&2
        fi
    done
}
# cancels the jobs submitted here that have not ended (after a failed check), then stops
# the daemons
SUBMITTED=()
cleanup() {
    if [ "${#SUBMITTED[@]}" -gt 0 ]; then
        timeout 10 scancel "${SUBMITTED[@]}" 2>/dev/null || true
    fi
    stop_daemons
}
trap cleanup EXIT

# waits up to $2 seconds for the command $1 to succeed
wait_for() {
    local what=$1 secs=$2 t=0
    until eval "$what" >/dev/null 2>&1; do
        t=$((t + 1))
        [ "$t" -le "$secs" ] || return 1
        sleep 1
    done
}

# ---------------------------------------------------------------------------------------
# 1. The cluster.

setup_cluster() {
    if timeout 10 scontrol ping 2>/dev/null | grep -q UP; then
        echo "== reusing the running Slurm cluster"
        return
    fi
    [ "$(id -u)" = 0 ] || fail "no Slurm cluster answers, and setting one up needs root"
    for tool in munged slurmctld slurmd; do
        command -v "$tool" >/dev/null || fail "$tool missing: apt-get install -y slurm-wlm munge"
    done
    if [ -f "$CONF" ] && ! grep -qF "$MARK" "$CONF"; then
        fail "$CONF exists and was not written by this script, but no slurmctld answers"
    fi
    local node
    node=$(slurmd -C | head -n 1)
    echo "== writing $CONF for: $node"
    mkdir -p /etc/slurm /var/spool/slurmctld /var/spool/slurmd /var/log/slurm
    cat >"$CONF" <<EOF
$MARK
ClusterName=mptrack-check
SlurmctldHost=$(hostname -s)(127.0.0.1)
SlurmUser=root
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
ReturnToService=2
MinJobAge=600
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldPidFile=/run/slurmctld.pid
SlurmdPidFile=/run/slurmd.pid
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MpiDefault=none
$node NodeAddr=127.0.0.1 State=UNKNOWN
PartitionName=debug Nodes=$(hostname -s) Default=YES MaxTime=INFINITE State=UP
EOF
    if ! timeout 5 munge -n </dev/null >/dev/null 2>&1; then
        echo "== starting munged"
        mkdir -p /run/munge /var/log/munge
        chown munge:munge /run/munge /var/log/munge
        [ -f /etc/munge/munge.key ] || { mungekey --create && chown munge:munge /etc/munge/munge.key; }
        runuser -u munge -- munged
        STARTED+=(munged)
        wait_for "munge -n </dev/null" 10 || fail "munged does not answer"
    fi
    echo "== starting slurmctld and slurmd"
    slurmctld
    STARTED+=(slurmctld)
    wait_for "scontrol ping | grep -q UP" 30 || fail "slurmctld does not answer (see /var/log/slurm/slurmctld.log)"
    slurmd
    STARTED+=(slurmd)
    wait_for "sinfo -h -o %t | grep -qE '^(idle|mix|alloc)'" 30 ||
        fail "the node is not idle: $(sinfo -h -o '%N %t %E')"
}


# ---------------------------------------------------------------------------------------
# Helpers.

# the fenced block after `<!-- slurm_check: NAME -->` in docs/sweep.md
block() {
    awk -v mark="<!-- slurm_check: $1 -->" '
        $0 == mark { found = 1; next }
        found == 1 && /^```/ { found = 2; next }
        found == 2 && /^```/ { exit }
        found == 2 { print }
    ' "$DOC"
}

# replaces the literal text $2 by $3 in file $1, which must contain it exactly once
subst() {
    local n
    n=$(grep -cF -- "$2" "$1" || true)
    [ "$n" = 1 ] || fail "$1: expected \`$2\` once (from docs/sweep.md), found it $n times"
    python3 -c '
import sys
path, old, new = sys.argv[1:]
text = open(path).read()
open(path, "w").write(text.replace(old, new))
' "$1" "$2" "$3"
}

# a job's state, e.g. PENDING, RUNNING, COMPLETED, FAILED, CANCELLED; "none" when Slurm
# has no record of it (an array task cancelled while pending leaves none)
job_state() {
    local s
    s=$(timeout 10 scontrol show job "$1" 2>/dev/null | grep -o 'JobState=[A-Z_]*' | head -n 1 | cut -d= -f2 || true)
    echo "${s:-none}"
}

# waits (at most WAIT s) for job $1 to end; prints its final state, or STUCK or TIMEOUT
wait_job() {
    local id=$1 t=0 state reason
    while :; do
        state=$(job_state "$id")
        case $state in
            PENDING | RUNNING | CONFIGURING | COMPLETING | REQUEUED | RESIZING | SUSPENDED | none) ;;
            *)
                echo "$state"
                return 0
                ;;
        esac
        reason=$(timeout 10 scontrol show job "$id" 2>/dev/null | grep -o 'Reason=[A-Za-z_]*' | head -n 1 || true)
        case $reason in
            *DependencyNeverSatisfied* | *PartitionConfig*)
                echo "job $id is $state with $reason: it would wait forever" >&2
                echo STUCK
                return 0
                ;;
        esac
        t=$((t + 1))
        if [ "$t" -gt "$WAIT" ]; then
            echo "job $id is still $state ($reason) after $WAIT s" >&2
            echo TIMEOUT
            return 0
        fi
        sleep 1
    done
}

# the states of the array's tasks: "0:COMPLETED 1:CANCELLED ..."
task_states() {
    local i out=""
    for i in $(seq 0 $((SHARDS - 1))); do
        out+="$i:$(job_state "${1}_$i") "
    done
    echo "${out% }"
}

# runs a submission block (file $1); sets JOBID and MERGEID from its last line
submit() {
    local line
    line=$(timeout 60 bash -euo pipefail "$1" | tail -n 1)
    echo "   $line"
    [[ $line =~ ^sweep:\ job\ ([0-9]+),\ merge:\ job\ ([0-9]+)$ ]] ||
        fail "$1 did not print 'sweep: job N, merge: job M'"
    JOBID=${BASH_REMATCH[1]}
    MERGEID=${BASH_REMATCH[2]}
    SUBMITTED+=("$JOBID" "$MERGEID")
}

# checks that out/sweep/all equals the unsharded sweep but for realtime_factor
check_merged() {
    [ -f out/sweep/all/runs.csv ] || fail "no out/sweep/all/runs.csv"
    python3 -c '
import csv, json, sys
merged, ref = sys.argv[1:]
def rows(d):
    with open(f"{d}/runs.csv", newline="") as f:
        r = list(csv.reader(f))
    i = r[0].index("realtime_factor")
    return [row[:i] + row[i + 1:] for row in r]
a, b = rows(merged), rows(ref)
shard = json.load(open(f"{merged}/sweep.json"))["shard"]
assert shard == "0/1", shard
assert a == b, "runs.csv differ"
ok = sum(1 for row in a[1:] if row[a[0].index("status")] == "ok")
print(f"   merged runs.csv: {len(a) - 1} runs ({ok} ok), equal to the unsharded sweep "
      f"but for realtime_factor; sweep.json: shard {shard}")
' out/sweep/all "$REF" || fail "the merge differs from the unsharded sweep"
}

# waits for the merge, which must fail and name shard $1 as missing
expect_missing() {
    local shard=$1 t0=$2 state log
    state=$(wait_job "$MERGEID")
    echo "   tasks: $(task_states "$JOBID"); merge: $state, $(($(date +%s) - t0)) s after the submission"
    [ "$state" = FAILED ] || fail "the merge job ended $state, not FAILED"
    log=logs/merge-$MERGEID.out
    grep -q "missing shards: $shard/$SHARDS" "$log" ||
        fail "$log does not name shard $shard/$SHARDS: $(cat "$log")"
    sed 's/^/   merge log: /' "$log"
}

# the documented recovery: rerun index 1, then merge
recover() {
    local state
    echo "   recovery: the documented rerun ('rerun' block) of index 1, then the merge"
    submit rerun.sh
    state=$(wait_job "$MERGEID")
    echo "   rerun task: $(job_state "${JOBID}_1"); merge: $state"
    [ "$state" = COMPLETED ] || fail "the merge after the rerun ended $state: $(cat "logs/merge-$MERGEID.out")"
    check_merged
}

# ---------------------------------------------------------------------------------------
# 2. The documented steps.

setup_cluster
echo "== cluster: $(sinfo -h -o 'partition %P, node %N, %c CPUs, %t' | head -n 1) ($(sinfo -V))"
echo "== mptrack: $(command -v mptrack) ($(mptrack --version))"
WORK=$(mktemp -d /tmp/mptrack-slurm-check.XXXXXX)
cd "$WORK"
ln -s "$ROOT/scenarios" scenarios
echo "== work folder $WORK"

block sweep.sbatch >sweep.sbatch
block submit >submit.sh
block rerun >rerun.sh
for f in sweep.sbatch submit.sh rerun.sh; do
    [ -s "$f" ] || fail "no \`<!-- slurm_check: ${f%.sh} -->\` block in docs/sweep.md"
done
subst sweep.sbatch "#SBATCH --array=0-9" "#SBATCH --array=0-$((SHARDS - 1))"
subst sweep.sbatch "--seeds 1..10000" "--seeds $SEEDS"
subst rerun.sh "--array=3 " "--array=1 "
subst rerun.sh "SHARDS=10 " "SHARDS=$SHARDS "
CPUS=$(grep -o 'cpus-per-task=[0-9]*' sweep.sbatch | cut -d= -f2)
NODE_CPUS=$(sinfo -h -o %c | head -n 1)
[ "$CPUS" -le "$NODE_CPUS" ] || fail "sweep.sbatch asks for $CPUS CPUs per task, the node has $NODE_CPUS"
echo "   blocks of docs/sweep.md: sweep.sbatch (with --array=0-$((SHARDS - 1)), --seeds $SEEDS), submit, rerun"

# The unsharded sweep that every merge must equal: the sbatch file's command without
# --jobs, --shard and --out.
scenario=$(grep -oE 'mptrack sweep [^ ]+' sweep.sbatch | cut -d' ' -f3)
mapfile -t vary < <(grep -oE "\-\-vary '[^']*'" sweep.sbatch | sed -E "s/--vary '(.*)'/\1/")
args=()
for v in "${vary[@]}"; do args+=(--vary "$v"); done
REF=$WORK/unsharded
timeout "$WAIT" mptrack sweep "$scenario" --seeds "$SEEDS" "${args[@]}" --out "$REF" >/dev/null
echo "   unsharded reference: mptrack sweep $scenario --seeds $SEEDS ${args[*]}"

echo "== 1. the documented submission ('submit' block)"
submit submit.sh
state=$(wait_job "$MERGEID")
echo "   tasks: $(task_states "$JOBID"); merge: $state"
[ "$state" = COMPLETED ] || fail "the merge job ended $state: $(cat "logs/merge-$MERGEID.out" 2>/dev/null)"
for i in $(seq 0 $((SHARDS - 1))); do
    [ -s "logs/sweep-${JOBID}_$i.out" ] || fail "no log logs/sweep-${JOBID}_$i.out"
done
echo "   logs: $(cd logs && ls "sweep-${JOBID}"_* "merge-$MERGEID.out" | tr '\n' ' ')"
grep -E '^merged ' "logs/merge-$MERGEID.out" | sed 's/^/   merge log: /'
check_merged

echo "== 2. shard 1/$SHARDS cancelled before it starts"
rm -rf out/sweep logs
cp submit.sh submit_held.sh
subst submit_held.sh "sbatch --parsable sweep.sbatch" "sbatch --parsable --hold sweep.sbatch"
t0=$(date +%s)
submit submit_held.sh
timeout 10 scancel "${JOBID}_1"
timeout 10 scontrol release "$JOBID"
expect_missing 1 "$t0"
recover

echo "== 3. shard 1/$SHARDS fails (its mptrack exits with 3)"
rm -rf out/sweep logs
mkdir -p failing
real=$(command -v mptrack)
{
    echo '#!/bin/sh'
    echo "# mptrack, but shard 1/$SHARDS fails"
    echo "case \" \$* \" in *' --shard 1/$SHARDS '*) echo 'simulated failure of shard 1/$SHARDS' >&2; exit 3 ;; esac"
    echo "exec '$real' \"\$@\""
} >failing/mptrack
chmod +x failing/mptrack
t0=$(date +%s)
PATH=$WORK/failing:$PATH submit submit.sh
expect_missing 1 "$t0"
grep -q "simulated failure" "logs/sweep-${JOBID}_1.out" || fail "the failed task's log does not say why"
echo "   task 1's log: $(cat "logs/sweep-${JOBID}_1.out")"
recover

echo "== all Slurm checks passed (work folder $WORK)"
