#!/usr/bin/env bash
# The performance-regression gate: builds two revisions of hands (git worktrees, separate build
# directories, the release preset's settings), runs their headline suites interleaved
# (A B A B ..., one `hands perf run` process per repetition and side) and compares them with
# `hands perf compare` (README "Gating a performance change").
#
#   tools/perf-gate.sh BASE_REV [CAND_REV]        CAND_REV defaults to HEAD
#
# Environment (all optional):
#   PERF_GATE_REPS=9            repetitions per side (>= 4; 9+ as compare.py recommends)
#   PERF_GATE_FILTER=regex      headline benchmarks to run (default: all; `hands perf run list=true`)
#   PERF_GATE_THRESHOLD=0.05    PERF_GATE_ALPHA=0.05   passed to hands perf compare
#   PERF_GATE_CAND_ENV='K=V ..' environment for the candidate's runs only, e.g.
#                               'HANDS_PERF_PLANT=physics/batch:0.15' or 'HANDS_KERNELS=avx2'
#   PERF_GATE_DIR=dir           where worktrees, builds and results live (default build/perf-gate);
#                               kept between runs, so a second gate only rebuilds what changed
# Both revisions must contain `hands perf` (this gate's commit or later).
# Exit: 0 no regression, 1 a regression, 2 bad input or a failed build/run.
set -euo pipefail

usage() { echo "usage: tools/perf-gate.sh BASE_REV [CAND_REV]" >&2; exit 2; }
[ $# -ge 1 ] && [ $# -le 2 ] || usage
repo=$(git -C "$(dirname "$0")/.." rev-parse --show-toplevel)
base_sha=$(git -C "$repo" rev-parse --verify -q "$1^{commit}") || { echo "perf-gate: unknown revision '$1'" >&2; exit 2; }
cand_sha=$(git -C "$repo" rev-parse --verify -q "${2:-HEAD}^{commit}") || { echo "perf-gate: unknown revision '${2:-HEAD}'" >&2; exit 2; }
reps=${PERF_GATE_REPS:-9}
[[ "$reps" =~ ^[0-9]+$ ]] && [ "$reps" -ge 4 ] || { echo "perf-gate: PERF_GATE_REPS=$reps: need an integer >= 4" >&2; exit 2; }
filter=${PERF_GATE_FILTER:-}
dir=${PERF_GATE_DIR:-$repo/build/perf-gate}
mkdir -p "$dir"
results="$dir/results-$(date -u +%Y%m%dT%H%M%SZ)"
mkdir -p "$results"
log="$results/gate.log"
now() { date +%s.%N; }
elapsed() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.1f", b - a }'; }
declare -a times=()
t_start=$(now)

# A worktree for one slot at one commit, built (incrementally if it was built before).
prepare() {  # slot sha
  local slot=$1 sha=$2 wt="$dir/$1"
  if [ -e "$wt/.git" ]; then
    git -C "$wt" checkout -q --detach "$sha"
  else
    git -C "$repo" worktree add -q --detach "$wt" "$sha"
  fi
  local t0; t0=$(now)
  if ! { cmake -S "$wt" -B "$wt/build/release" -G Ninja -DCMAKE_BUILD_TYPE=Release -DHANDS_WERROR=ON \
           -DHANDS_BUILD_TESTS=OFF -DHANDS_BUILD_BENCH=OFF > "$results/configure-$slot.log" 2>&1 &&
         cmake --build "$wt/build/release" -j "$(nproc)" --target hands > "$results/build-$slot.log" 2>&1; }; then
    echo "perf-gate: building $slot (${sha:0:12}) failed; see $results/build-$slot.log" >&2
    tail -20 "$results/build-$slot.log" >&2 || true
    exit 2
  fi
  times+=("build $slot (${sha:0:12}): $(elapsed "$t0" "$(now)") s")
  if ! "$wt/build/release/hands" perf run list=true > /dev/null 2>&1; then
    echo "perf-gate: revision ${sha:0:12} has no 'hands perf run' (older than the gate); compare newer revisions" >&2
    exit 2
  fi
}

echo "perf-gate: base ${base_sha:0:12} ($1), cand ${cand_sha:0:12} (${2:-HEAD}), $reps repetitions each, filter '${filter}'"
echo "perf-gate: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //'), $(nproc) CPUs, load average $(cut -d' ' -f1-3 /proc/loadavg)"
prepare base "$base_sha"
bin_base="$dir/base/build/release/hands"
if [ "$cand_sha" = "$base_sha" ]; then
  bin_cand=$bin_base  # the same revision: one build, the same binary on both sides (an A/A run)
  echo "perf-gate: same revision on both sides: one build, same binary"
else
  prepare cand "$cand_sha"
  bin_cand="$dir/cand/build/release/hands"
fi

last_out=""
run_one() {  # side binary rep [env...]; sets last_out to the result file
  local side=$1 bin=$2 rep=$3; shift 3
  local out="$results/$side-$rep.json" t0; t0=$(now)
  if ! env "$@" "$bin" perf run rev="$( [ "$side" = base ] && echo "$base_sha" || echo "$cand_sha")" \
       ${filter:+filter="$filter"} out="$out" >> "$log" 2>&1; then
    echo "perf-gate: $side repetition $rep failed; see $log" >&2
    tail -20 "$log" >&2
    exit 2
  fi
  times+=("run $side $rep: $(elapsed "$t0" "$(now)") s")
  last_out=$out
}

base_files=() cand_files=()
read -r -a cand_env <<< "${PERF_GATE_CAND_ENV:-}"
for ((i = 1; i <= reps; ++i)); do
  run_one base "$bin_base" "$i"
  base_files+=("$last_out")
  run_one cand "$bin_cand" "$i" "${cand_env[@]}"
  cand_files+=("$last_out")
  echo "perf-gate: repetition $i/$reps done ($(elapsed "$t_start" "$(now)") s so far, load $(cut -d' ' -f1 /proc/loadavg))"
done

join() { local IFS=,; echo "$*"; }
echo
set +e
"$bin_cand" perf compare base="$(join "${base_files[@]}")" cand="$(join "${cand_files[@]}")" \
  threshold="${PERF_GATE_THRESHOLD:-0.05}" alpha="${PERF_GATE_ALPHA:-0.05}" | tee "$results/compare.txt"
code=${PIPESTATUS[0]}
set -e
echo
echo "where the time went:"
for t in "${times[@]}"; do echo "  $t"; done
echo "  total: $(elapsed "$t_start" "$(now)") s (results in $results)"
exit "$code"
