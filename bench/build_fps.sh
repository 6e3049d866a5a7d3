#!/usr/bin/env bash
# End-to-end build speed (issue 6): `spectramap build` over a 300-frame simulated 640x480 toilet
# log, RUNS times, overlapped stages (the default) and one after another, printing frames per
# second, CPU seconds (user + sys) and the time per stage. Run it on otherwise idle cores.
#   bench/build_fps.sh [RUNS] [OUT]      (default 3 runs, out/build_fps)
set -euo pipefail
cd "$(dirname "$0")/.."
runs=${1:-3}
out=${2:-out/build_fps}
cargo build --release -p mapping
bin=${CARGO_TARGET_DIR:-target}/release/spectramap
mkdir -p "$out"
if [ ! -f "$out/sim/log.mcap" ]; then
    "$bin" --quiet simulate --scene toilet --frames 300 --seed 1 --calib-views 0 --out "$out/sim"
fi
printf '[pipeline]\noverlap_stages = false\n' > "$out/sequential.toml"
for mode in overlapped sequential; do
    extra=()
    [ "$mode" = sequential ] && extra=(--config "$out/sequential.toml")
    for i in $(seq "$runs"); do
        /usr/bin/time -f "cpu %U user %S sys, peak RSS %M KB" -o "$out/time.txt" \
            "$bin" --quiet build "$out/sim/log.mcap" --rig "$out/sim/gt/rig.json" --out "$out/$mode.smap" \
            --gt "$out/sim/gt/groundtruth.tum" "${extra[@]}" > "$out/build.txt"
        echo "$mode run $i: $(head -1 "$out/build.txt" | sed 's/.*voxels ([0-9.]* MB), //') | $(cat "$out/time.txt") | $(grep ATE "$out/build.txt" | cut -d';' -f1)"
    done
done
