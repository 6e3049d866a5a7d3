#!/usr/bin/env bash
# Long-walk benchmark (issue 7): a long simulated ward walk built into a map, reporting peak RSS
# and frames per second, to show that memory is bounded by the map, not by the log's length.
#   bench/long_walk.sh [FRAMES] [OUT]      (default 5000 frames, out/long_walk)
set -euo pipefail
cd "$(dirname "$0")/.."
frames=${1:-5000}
out=${2:-out/long_walk}
cargo build --release -p mapping
bin=target/release/spectramap
mkdir -p "$out"
"$bin" --quiet simulate --scene ward --frames "$frames" --seed 3 --calib-views 0 --fast --out "$out/sim"
/usr/bin/time -v "$bin" --quiet build "$out/sim/log.mcap" --rig "$out/sim/gt/rig.json" --out "$out/ward.smap" \
    --trajectory "$out/ward.tum" --gt "$out/sim/gt/groundtruth.tum" 2> "$out/time.txt" | tee "$out/build.txt"
grep -E "Maximum resident set size|Elapsed" "$out/time.txt"
ls -l "$out/sim/log.mcap" "$out/ward.smap"
