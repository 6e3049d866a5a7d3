#!/bin/bash
# Alternates two builds of the fusion CPU-time example on the same frame, so that the VM's drift
# (10-50 % within an hour on the 2-core machines) falls on both alike, and prints each build's
# median wall time a fuse and in how many of the pairs the second one was faster.
#
#   bench/fusion_alternate.sh THREADS ROUNDS FUSES OLD_BIN NEW_BIN
#
# The binaries are copies of target/release/examples/fusion_cpu_time built at the two commits
# (`cargo build --release -p registration --example fusion_cpu_time`). Each run at the highest
# priority (run as root, nothing else running); e.g. `bench/fusion_alternate.sh 2 12 300 old new`.
set -euo pipefail
T=$1; R=$2; N=$3; A=$4; B=$5
echo -20 > /proc/self/autogroup 2>/dev/null || true
for _ in $(seq 1 "$R"); do
  for b in "$A" "$B"; do
    echo "$(basename "$b") $(RAYON_NUM_THREADS=$T nice -n -20 "$b" "$N" | grep -o '[0-9.]* ms wall' | cut -d' ' -f1)"
  done
done | python3 -c "
import sys, collections
d = collections.defaultdict(list); order = []
for line in sys.stdin:
    k, v = line.split(); d[k].append(float(v))
    if k not in order: order.append(k)
for k in order:
    v = sorted(d[k]); print(k, 'median', v[len(v) // 2], 'ms, min', v[0], 'ms, runs', d[k])
if len(order) == 2:
    pairs = list(zip(d[order[0]], d[order[1]]))
    r = sorted(b / a for a, b in pairs)
    print(order[1], 'faster in', sum(b < a for a, b in pairs), 'of', len(pairs), 'pairs; median ratio', round(r[len(r) // 2], 4))
"
