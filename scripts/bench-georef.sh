#!/usr/bin/env bash
# Georeferencing throughput, the figures of BENCHMARKS.md "Georeferencing":
#  1. criterion: VLP-16 packets (decoding included) + IMU + RTK through the streaming
#     georeferencer, with and without LAS writing (to memory), one core;
#  2. end to end: `lidarnav cloud` on a simulated recording → LAS (release build), wall time,
#     CPU time and points/s.
# There is no independent georeferencing peer to install for this pipeline (the public tools
# that do LiDAR/INS/GNSS georeferencing are proprietary); the LAS it writes is cross-checked by
# scripts/check-georef.sh.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-target}"
taskset_cmd=""
command -v taskset >/dev/null && taskset_cmd="taskset -c 0"

$taskset_cmd cargo bench -p lidarnav-georef --bench georef -- --warm-up-time 1 --measurement-time 5

cargo build --release --quiet -p lidarnav
bin="$CARGO_TARGET_DIR/release/lidarnav"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$bin" --quiet simulate square --duration 60 --seed 5 -o "$tmp/rec.mcap"
cat >"$tmp/rover.toml" <<'TOML'
[georef.misalignment]
heading_deg = 12.0
TOML
start=$(date +%s.%N)
/usr/bin/time -f "%e s wall, %U s user, %M kB max RSS" $taskset_cmd \
  "$bin" --json cloud "$tmp/rec.mcap" -o "$tmp/cloud.las" --config "$tmp/rover.toml" >"$tmp/out.json"
end=$(date +%s.%N)
python3 - "$tmp/out.json" "$start" "$end" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
dt = float(sys.argv[3]) - float(sys.argv[2])
n = r["summary"]["points_in"]
print(f"lidarnav cloud: {n} input points, {r['points_written']} written in {dt:.2f} s "
      f"= {n / dt / 1e6:.2f} M points/s end to end (MCAP read + decode + sync + georef + LAS)")
PY
