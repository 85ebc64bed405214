#!/usr/bin/env bash
# Real-time factor of the simulator. There is no peer that emits VLP-16/MIP/SBP wire bytes
# (CARLA/Gazebo produce point clouds, not packets, and are not installable here), so this times
# our own paths: the criterion benchmark (one simulated second of `benches`, VLP-16 at 10 Hz,
# strongest and dual; `park` with rough ground) and the whole `lidarnav simulate` command
# writing MCAP, on one core.
set -eu
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$PWD/target}"
taskset -c 0 cargo bench -p lidarnav-sim --bench sim_rtf -- --warm-up-time 1 --measurement-time 5
cargo build -q --release -p lidarnav
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
for s in benches park clutter; do
  taskset -c 0 "$CARGO_TARGET_DIR/release/lidarnav" simulate "$s" --duration 20 -o "$tmp/$s.mcap" --json \
    | python3 -c 'import json,sys; d=json.load(sys.stdin); print(f"{d[\"scenario\"]:8s} 20 s simulated in {d[\"wall_seconds\"]:.2f} s: {d[\"real_time_factor\"]:.1f}x real time, {d[\"stats\"][\"lidar_returns\"]} returns, {d[\"mcap_messages\"]} MCAP messages")'
done
