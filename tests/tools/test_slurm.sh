#!/usr/bin/env bash
# A real Slurm in the tests (ctest label `slurm`): munge, slurmctld and slurmd from Debian's
# slurm-wlm, with their key, socket, config, state and logs in a temporary directory (this host
# as the only node, on loopback ports of its own), so it clashes with no system munge or Slurm.
# It submits the 4 tiny runs of sweeps/tiny.toml as one job array throttled to %2, sends USR1 to
# the batch shell of run 0 while it trains (`scancel -s USR1 -b`, as Slurm does before a time
# limit), and checks that run 0 checkpointed, requeued itself (restart count 1), resumed,
# finished, appended both attempts to its one log, and wrote an eval.csv byte-identical to the
# same run done locally without interruption. It stops the daemons it started by their pids and
# checks that no process it started is left.
#
# usage: test_slurm.sh HANDS_BINARY SWEEP_FILE      (exit 77 = skipped: not root, or no Slurm)
set -euo pipefail
hands=$1
sweep_file=$2
start_time=$SECONDS

skip() { echo "SKIPPED: $*"; exit 77; }
fail() { echo "FAILED: $*"; exit 1; }
[ "$(id -u)" -eq 0 ] || skip "needs root (SlurmUser=root, as CI runs)"
for c in munged mungekey slurmctld slurmd sbatch squeue scontrol scancel sinfo; do
  command -v "$c" > /dev/null || skip "$c is missing (bash tools/setup.sh installs slurm-wlm and munge)"
done

# Job steps run under slurmstepd, whose command line names no file of ours: note the ones that
# exist before (another Slurm's), so that any new one left at the end is known to be ours.
steps_before=" $( (pgrep -x slurmstepd || true) | tr '\n' ' ') "
tmp=$(mktemp -d /tmp/hands_slurm.XXXXXX)
chmod 0755 "$tmp"
daemon_pids=()
# The sweep with 3x its frames: a tiny run takes ~4 s on a fast idle CPU, and train.csv is
# buffered, so with 1 600 frames the first rows could appear so late that the USR1 below arrived
# as the run finished (seen: "Job can not be altered now" and one attempt). 4 800 frames leave
# seconds of training after the first rows on any machine.
sed -E 's/^frames = [0-9]+/frames = 4800/' "$sweep_file" > "$tmp/sweep.toml"
grep -q '^frames = 4800$' "$tmp/sweep.toml" || fail "no frames key in $sweep_file"
sweep_file=$tmp/sweep.toml
job=""

# Polls `$1` (a shell condition) every 0.5 s for at most $2 seconds.
wait_for() {
  local cond=$1 limit=$2 t=0
  until eval "$cond"; do
    sleep 0.5
    t=$((t + 1))
    [ $t -lt $((2 * limit)) ] || return 1
  done
}

show_logs() {
  for f in "$tmp"/slurmctld.log "$tmp"/slurmd.log "$tmp"/munged.log "$tmp"/sweep/logs/*.out; do
    [ -f "$f" ] || continue
    echo "---- $f (last 30 lines)"
    tail -n 30 "$f"
  done
}

cleanup() {
  local rc=$?
  set +e
  [ $rc -eq 0 ] || show_logs
  if [ -n "$job" ]; then
    scancel "$job" 2> /dev/null
    wait_for '[ -z "$(squeue -h -j "$job" 2> /dev/null)" ]' 40
  fi
  # Daemons in reverse order of start, by pid: TERM, then KILL if one hangs.
  for ((i = ${#daemon_pids[@]} - 1; i >= 0; i--)); do
    pid=${daemon_pids[$i]}
    kill "$pid" 2> /dev/null
    for _ in $(seq 50); do kill -0 "$pid" 2> /dev/null || break; sleep 0.2; done
    kill -9 "$pid" 2> /dev/null
    wait "$pid" 2> /dev/null
  done
  # Anything left that was started here (a job step, a hands process) names this directory.
  left=$(pgrep -f "$tmp" || true)
  for pid in $(pgrep -x slurmstepd); do
    case "$steps_before" in *" $pid "*) ;; *) left="$left $pid" ;; esac
  done
  left=$(echo $left)
  if [ -n "$left" ]; then
    echo "FAILED: processes left behind:"
    ps -o pid,ppid,cmd -p $left
    kill -9 $left 2> /dev/null
    rc=1
  fi
  [ -n "${HANDS_KEEP_SLURM_DIR:-}" ] || rm -rf "$tmp"
  echo "slurm test: $((SECONDS - start_time)) s"
  exit $rc
}
trap cleanup EXIT

# munge: its own key and socket.
mungekey --create --keyfile="$tmp/munge.key" --bits=1024
chmod 0400 "$tmp/munge.key"
munged --foreground --force --key-file="$tmp/munge.key" --socket="$tmp/munge.socket" \
  --pid-file="$tmp/munged.pid" --log-file="$tmp/munged.log" --seed-file="$tmp/munged.seed" 2> "$tmp/munged.err" &
daemon_pids+=($!)
wait_for '[ -S "$tmp/munge.socket" ]' 10 || fail "munged did not start: $(cat "$tmp/munged.err")"

# slurm.conf: this host as the only node with its real CPUs and memory (slurmd -C).
host=$(hostname -s)
node_line=$(slurmd -C | head -n 1)
port=$((20000 + RANDOM % 20000))
mkdir -p "$tmp/state" "$tmp/spool"
cat > "$tmp/slurm.conf" << EOF
ClusterName=handstest
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=$port
SlurmdPort=$((port + 1))
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
# cred_expire: also how long a requeued job waits before it may start again (120 s by default).
AuthInfo=socket=$tmp/munge.socket,cred_expire=10
CredType=cred/munge
StateSaveLocation=$tmp/state
SlurmdSpoolDir=$tmp/spool
SlurmctldPidFile=$tmp/slurmctld.pid
SlurmdPidFile=$tmp/slurmd.pid
SlurmctldLogFile=$tmp/slurmctld.log
SlurmdLogFile=$tmp/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
MpiDefault=none
KillWait=30
MinJobAge=600
$node_line NodeAddr=127.0.0.1 State=UNKNOWN
PartitionName=test Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
export SLURM_CONF=$tmp/slurm.conf
slurmctld -D -i -f "$SLURM_CONF" > "$tmp/slurmctld.out" 2>&1 &
daemon_pids+=($!)
slurmd -D -f "$SLURM_CONF" -N "$host" > "$tmp/slurmd.out" 2>&1 &
daemon_pids+=($!)
wait_for 'sinfo -h -N -o %t 2> /dev/null | grep -q idle' 30 || fail "the node did not come up idle"
echo "slurm up after $((SECONDS - start_time)) s: $node_line"

# The sweep as one array job, 2 at a time, 1 CPU each.
"$hands" sweep file="$sweep_file" backend=slurm dir="$tmp/sweep" jobs=2 cpus_per_task=1 time=10:00
job=$(head -n 1 "$tmp/sweep/slurm_jobs.txt")
grep -q -- "--array=0-3%2" "$tmp/sweep/sbatch.sh" || fail "sbatch.sh has no --array=0-3%2"

# Preempt run 0 while it trains: USR1 to its batch shell (hands itself, through exec).
rows() { cat "$tmp/sweep/runs/0/train.csv" 2> /dev/null | wc -l; }
wait_for '[ "$(rows)" -ge 3 ]' 120 || fail "run 0 did not start training"
running=$(squeue -h -r -j "$job" -t RUNNING -o %K | wc -l)
[ "$running" -le 2 ] || fail "$running array tasks ran at once despite %2"
# scancel answers "Job can not be altered now, try again later" while the signalled job requeues
# itself and goes on retrying, which would signal the restarted job too: one try, at most 3 s.
for try in 1 2 3; do
  timeout 3 scancel -s USR1 -b "${job}_0" || true
  echo "sent USR1 to ${job}_0 after $((SECONDS - start_time)) s"
  wait_for 'grep -q "^end attempt=1 " "$tmp/sweep/runs/0/attempts.log"' 10 && break
done

done_count() { ls "$tmp"/sweep/runs/*/DONE 2> /dev/null | wc -l; }
wait_for '[ "$(done_count)" -eq 4 ]' 200 || fail "only $(done_count) of 4 runs finished"
echo "all 4 runs done after $((SECONDS - start_time)) s"

# Run 0: two attempts, the second a restart (SLURM_RESTART_COUNT=1) resuming its checkpoint.
attempts=$tmp/sweep/runs/0/attempts.log
cat "$attempts"
[ "$(grep -c '^start ' "$attempts")" -eq 2 ] || fail "run 0 did not run twice"
grep '^end attempt=1 ' "$attempts" | grep -q 'code=138' || fail "attempt 1 did not stop on USR1 (138)"
grep '^start attempt=2 ' "$attempts" | grep -q 'restart_count=1 .* resume=1' ||
  fail "attempt 2 is not a requeued resume"
log=$tmp/sweep/logs/${job}_0.out
grep -q 'attempt 1, SLURM_RESTART_COUNT=0' "$log" || fail "the log lost attempt 1 (not appended)"
grep -q 'attempt 2, SLURM_RESTART_COUNT=1' "$log" || fail "the log has no attempt 2"
grep -q 'requeued' "$log" || fail "run 0 did not requeue itself"
grep -q '^resumed ' "$log" || fail "run 0 did not resume from its checkpoint"
scontrol show job "${job}_0" | grep -q 'Restarts=1' || fail "Slurm does not count one restart"
for i in 1 2 3; do
  [ "$(grep -c '^start ' "$tmp/sweep/runs/$i/attempts.log")" -eq 1 ] || fail "run $i ran more than once"
done

# The same run locally, uninterrupted: identical evaluations.
"$hands" sweep file="$sweep_file" dir="$tmp/local" only=0 jobs=1 threads=1 > "$tmp/local.out" 2>&1 ||
  { cat "$tmp/local.out"; fail "the local run failed"; }
cmp "$tmp/local/runs/0/eval.csv" "$tmp/sweep/runs/0/eval.csv" || fail "eval.csv differs from the local run"
cmp "$tmp/local/runs/0/eval_episodes.csv" "$tmp/sweep/runs/0/eval_episodes.csv" ||
  fail "eval_episodes.csv differs from the local run"
"$hands" sweep status dir="$tmp/sweep"
echo "PASSED: requeued on USR1, resumed, identical to the uninterrupted run"
