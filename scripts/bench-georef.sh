#!/usr/bin/env bash
# Georeferencing throughput, the figures of BENCHMARKS.md "Georeferencing" (release builds):
#  1. criterion (`cargo bench -p lidarnav-georef --bench georef`): VLP-16 packets (decoding
#     included) + IMU + RTK through the streaming `WireGeoreferencer`, with and without LAS
#     writing to memory; and one second of a full-rate VLP-16 (289 536 points, 100 Hz IMU,
#     10 Hz RTK) fed record by record — its time per iteration is the share of one core the
#     live pipeline needs;
#  2. end to end: `lidarnav cloud` on a simulated recording (`lidarnav simulate`) → LAS,
#     pinned to one core: CPU time and points/s (MCAP read + decode + sync + georef + LAS).
# There is no independent georeferencing peer to install for this pipeline (the public tools
# that do LiDAR/INS/GNSS georeferencing are proprietary); the LAS it writes is cross-checked by
# scripts/check-georef.sh.
# Usage: scripts/bench-georef.sh [SECONDS]   (LIDARNAV_BIN=... to use a prebuilt release binary;
#        BENCH_TIME=3 criterion measurement time, s)
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$PWD/target}"
secs="${1:-60}"
pin=""
command -v taskset >/dev/null && pin="taskset -c 0"

$pin cargo bench -p lidarnav-georef --bench georef -- \
  --warm-up-time 1 --measurement-time "${BENCH_TIME:-3}"
est="$CARGO_TARGET_DIR/criterion/georef_streaming/one_second_of_vlp16_at_full_rate/new/estimates.json"
python3 - "$est" <<'PY'
import json, sys
e = json.load(open(sys.argv[1]))
ns = e["mean"]["point_estimate"]
print(f"streaming: 1 s of a full-rate VLP-16 (289 536 points) in {ns / 1e6:.1f} ms "
      f"= {ns / 1e7:.2f} % of one core; at 300 000 points/s: {ns / 1e7 * 300000 / 289536:.2f} %")
PY

bin="${LIDARNAV_BIN:-}"
if [ -z "$bin" ]; then
  cargo build --release --quiet -p lidarnav
  bin="$CARGO_TARGET_DIR/release/lidarnav"
fi
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$bin" --quiet simulate square --duration "$secs" --seed 5 -o "$tmp/rec.mcap"
# the square builtin's true misalignment, so that the run is a single pass
cat >"$tmp/rover.toml" <<'TOML'
[georef.misalignment]
heading_deg = 12.0
TOML
for run in 1 2 3; do
  /usr/bin/time -f "%e %U %S" -o "$tmp/time.$run" $pin \
    "$bin" --json cloud "$tmp/rec.mcap" -o "$tmp/cloud.las" --config "$tmp/rover.toml" >"$tmp/out.json"
done
python3 - "$tmp" <<'PY'
import json, sys
d = sys.argv[1]
r = json.load(open(f"{d}/out.json"))
n = r["summary"]["points_in"]
runs = [tuple(map(float, open(f"{d}/time.{k}").read().split()[-3:])) for k in (1, 2, 3)]
wall, user, sys_ = min(runs, key=lambda t: t[1] + t[2])
cpu = user + sys_
print(f"lidarnav cloud (one core, best of 3): {n} input points, {r['points_written']} written; "
      f"{cpu:.2f} s CPU ({user:.2f} user + {sys_:.2f} sys), {wall:.2f} s wall; "
      f"{n / cpu / 1e6:.2f} M points per CPU second end to end "
      f"(MCAP read + decode + sync + georef + LAS write)")
PY
