#!/usr/bin/env bash
# The onboard process at full sensor rate, the figures of BENCHMARKS.md "Onboard process":
# `lidarnav simulate SCENARIO --live` streams the VLP-16 (754 packets/s, ≈ 190 k returns/s on the
# square; the sensor's 300 k points/s is the all-returns figure), the 100 Hz IMU and the 10 Hz
# RTK over loopback UDP and pseudo-terminals; `lidarnav run` maps them (survey) and records
# every byte. Prints run's wall time per stage (share of one core), its process CPU (readers,
# recorder and zstd included), peak memory, drops and losses, then checks that the recording
# decodes completely (`lidarnav inspect`) and that its replay gives the same map and cloud.
# Usage: scripts/bench-live.sh [SIM_SECONDS] [SPEED] [SCENARIO]
#   (LIDARNAV_BIN=... a prebuilt release binary; SPEED 2 streams twice as fast, for soaks;
#    BENCH_LIVE_CLOUD=false: no cloud.las, for hour-long soaks — it grows by ≈ 3.5 MB/s)
set -euo pipefail
cd "$(dirname "$0")/.."
secs="${1:-60}"
speed="${2:-1}"
scenario="${3:-test-data/live/square-live.toml}"
bin="${LIDARNAV_BIN:-}"
cloud="${BENCH_LIVE_CLOUD:-true}"
outputs="map.bt"
[ "$cloud" = true ] && outputs="map.bt cloud.las"
if [ -z "$bin" ]; then
  cargo build --release -p lidarnav >&2
  bin="$PWD/target/release/lidarnav"
fi
tmp="$(mktemp -d)"
trap 'kill $(jobs -p) 2>/dev/null || true; rm -rf "$tmp"' EXIT
port() { python3 -c 'import socket; s=socket.socket(socket.AF_INET, socket.SOCK_DGRAM); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])'; }
cat >"$tmp/rover.toml" <<TOML
[georef.misalignment]
heading_deg = 12.0
[lidar]
bind = "127.0.0.1"
data_port = $(port)
position_port = $(port)
[imu]
device = "$tmp/imu"
baud = 921600
[rtk]
device = "$tmp/rtk"
baud = 115200
[startup]
timeout_s = 60
[record]
queue = 65536
cloud = $cloud
[agent]
area_min_m = [-15.0, -15.0]
area_max_m = [15.0, 15.0]
TOML
"$bin" -q simulate "$scenario" --live --no-truth --config "$tmp/rover.toml" \
  --imu-link "$tmp/imu" --rtk-link "$tmp/rtk" --duration "$secs" --speed "$speed" \
  --start-delay 2 --json >"$tmp/sim.json" &
sim=$!
while [ ! -e "$tmp/imu" ] || [ ! -e "$tmp/rtk" ]; do sleep 0.05; done
"$bin" -q run "$tmp/rover.toml" --record "$tmp/live" >/dev/null &
run=$!
# resident memory of `run` every 10 s
( while kill -0 $run 2>/dev/null; do
    awk '/VmRSS/ {print $2}' /proc/$run/status 2>/dev/null >>"$tmp/rss.txt" || true; sleep 10
  done ) &
wait $sim
sleep 1
kill -INT $run
wait $run
# the outputs' sizes and digests; a long soak's cloud is large, so the live one is kept only as
# its digest (the replay's is compared with it)
du -b "$tmp/live"/* | sed "s|$tmp/||" >"$tmp/sizes.txt"
for f in $outputs; do sha256sum <"$tmp/live/$f" | cut -d' ' -f1 >"$tmp/live/$f.sha256"; done
rm -f "$tmp/live/cloud.las"
"$bin" -q run "$tmp/rover.toml" --replay "$tmp/live/run.mcap" --record "$tmp/replay" >/dev/null
for f in $outputs; do sha256sum <"$tmp/replay/$f" | cut -d' ' -f1 >"$tmp/replay/$f.sha256"; done
python3 - "$tmp" "$secs" "$speed" "$outputs" <<'PY'
import json, sys
d, secs, speed, outputs = sys.argv[1], float(sys.argv[2]), float(sys.argv[3]), sys.argv[4].split()
s = json.load(open(f"{d}/live/summary.json"))
sim = json.load(open(f"{d}/sim.json"))
wall = s["survey_seconds"]
p = s["processed"]
st = p["stage_cpu_s"]
print(f"streamed {secs:.0f} s of sensors at {speed}× real time; run surveyed {wall:.1f} s wall")
print(f"  processed: {p['lidar_packets']} VLP-16 packets ({p['lidar_packets']/wall:.0f}/s), "
      f"{p['imu_reads']} IMU reads, {p['gnss_reads']} RTK reads, {s['agent']['points_in']} points into the map updates")
tot = 0.0
for k in ["decode_sync_georef", "map", "cloud", "record"]:
    tot += st[k]
    print(f"  {k:20s} {st[k]:8.2f} CPU-s = {100*st[k]/wall:5.1f} % of one core")
print(f"  {'pipeline thread':20s} {tot:8.2f} CPU-s = {100*tot/wall:5.1f} % of one core")
cpu = s.get("cpu_s")
if cpu:
    print(f"  process CPU (all threads, incl. start-up): {cpu:.1f} s = {100*cpu/s['wall_seconds']:.1f} % of one core")
a = s["agent"]
print(f"  map updates: {a['map_updates']}, p50 {a['map_update_ms']['p50_ms']:.2f} ms, "
      f"p99 {a['map_update_ms']['p99_ms']:.2f} ms")
rss = [int(x) / 1024 for x in open(f"{d}/rss.txt").read().split()]
print(f"  peak RSS {s['peak_rss_mb']:.0f} MB; RSS every 10 s (MB): " + " ".join(f"{x:.0f}" for x in rss))
drops = sum(x["dropped_messages"] for x in s["sources"])
r = s["recording"]
total = sum(p[k] for k in ["lidar_packets", "position_packets", "imu_reads", "gnss_reads", "other"])
print(f"  queue drops {drops}; recording: {r['written']} of {total} messages written, "
      f"{r['dropped']} dropped, {r['lost']} lost, finished {r['finished']}")
sent = sim["wire"]["counts"]
print(f"  emitter: at most {sim['wire']['max_late_s']*1000:.1f} ms late; sent " +
      ", ".join(f"{t} {c['messages']}" for t, c in sent.items()))
rp = json.load(open(f"{d}/replay/summary.json"))
keys = ["lidar_packets", "position_packets", "imu_reads", "gnss_reads"]
print(f"  the recording decodes completely: loss {rp['recording_loss']}, replayed messages equal "
      f"the processed ones: {all(rp['processed'][k] == p[k] for k in keys)}")
same = all(open(f"{d}/live/{f}.sha256").read() == open(f"{d}/replay/{f}.sha256").read()
           for f in outputs)
print("  outputs (bytes): " + ", ".join(" ".join(l.split()[::-1]) for l in open(f"{d}/sizes.txt")))
print(f"  replay gives the same {' and '.join(outputs)}: {same}")
PY
"$bin" -q inspect "$tmp/live/run.mcap" | head -8
