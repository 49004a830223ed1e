#!/usr/bin/env bash
# hands' DrQ-v2 update against the PyTorch peer (tools/peer/drqv2_torch.py) on this machine, in one
# run: the paper's scale (84x84, batch 256, hidden 1024, 2 threads) and the studies' (32x32,
# batch 64, hidden 256, 1 thread), for h+p and h+3+p+vib3, fp32. Run by hand on a quiet machine
# (not in CI); prints each pair's updates/s and the ratio, and the CPU.
#   bash tools/peer/compare.sh [build/release]
# PyTorch gets tcmalloc (Debian's libtcmalloc-minimal4, installed here if missing when run as root)
# and torch.set_num_threads(threads); without tcmalloc glibc malloc page-faults its activations.
set -euo pipefail
cd "$(dirname "$0")/../.."
build="${1:-build/release}"
tc=/usr/lib/x86_64-linux-gnu/libtcmalloc_minimal.so.4
if [ ! -e "$tc" ] && [ "$(id -u)" -eq 0 ]; then
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends libtcmalloc-minimal4 python3-torch >/dev/null
fi
preload=""
[ -e "$tc" ] && preload="$tc" || echo "compare: no tcmalloc ($tc): PyTorch runs on glibc malloc (slower)" >&2
echo "cpu: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), $(nproc) cpus, $(grep -o 'avx512[a-z_0-9]*\|avx2\|amx[a-z_0-9]*' /proc/cpuinfo | sort -u | tr '\n' ' ')"
ours() {  # filter -> median updates_per_s
  "$build/bench/bench_update" --benchmark_filter="$1" --benchmark_repetitions=3 --benchmark_report_aggregates_only=true \
      --benchmark_format=json 2>/dev/null |
    /usr/bin/python3 -c 'import json,sys; d=json.load(sys.stdin); print([b for b in d["benchmarks"] if b.get("aggregate_name")=="median"][0]["updates_per_s"])'
}
theirs() {  # preset scale threads -> median updates_per_s
  LD_PRELOAD="$preload" /usr/bin/python3 tools/peer/drqv2_torch.py --preset "$1" --scale "$2" --threads "$3" |
    sed -n 's/.*updates_per_s=\([0-9.]*\).*/\1/p'
}
printf "%-12s %-6s %7s %12s %12s %7s\n" preset scale threads hands torch ratio
for row in "h+p paper 2 BM_Update/preset:0/threads:2/bf16:0" "h+3+p+vib3 paper 2 BM_Update/preset:2/threads:2/bf16:0" \
           "h+p study 1 BM_UpdateStudy/preset:0/bf16:0" "h+3+p+vib3 study 1 BM_UpdateStudy/preset:2/bf16:0"; do
  set -- $row
  a=$(ours "$4/"); b=$(theirs "$1" "$2" "$3")
  printf "%-12s %-6s %7s %12.3f %12.3f %7.2f\n" "$1" "$2" "$3" "$a" "$b" "$(echo "$a / $b" | bc -l)"
done
