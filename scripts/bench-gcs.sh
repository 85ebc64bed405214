#!/usr/bin/env bash
# Ground station page with a large map: the synthetic feeder (crates/gcs/examples/synthetic.rs:
# N occupied voxels, 500 added and 50 removed per second, a rover at 1 m/s, 2000 points per
# half second) against headless Chromium; prints the page's frame (draw) times while panning
# and the stream's bandwidth as JSON. Usage: bench-gcs.sh [VOXELS] [SECONDS]
set -eu
cd "$(dirname "$0")/.."
voxels="${1:-100000}"; seconds="${2:-30}"
[ -x /usr/bin/chromium ] && python3 -c 'import playwright.sync_api' 2>/dev/null \
  || { echo "SKIP: needs /usr/bin/chromium and playwright (scripts/install-test-deps.sh)"; exit 0; }
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$PWD/target}"
cargo build -q -p lidarnav-gcs --example synthetic
port=$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
token=$(python3 -c 'import secrets; print(secrets.token_hex(16))')
"$CARGO_TARGET_DIR/debug/examples/synthetic" --addr "127.0.0.1:$port" --voxels "$voxels" \
  --seconds $((seconds + 30)) --token "$token" > /dev/null &
feeder=$!
trap 'kill $feeder 2>/dev/null' EXIT
sleep 2
python3 scripts/gcs_browser.py bench "http://127.0.0.1:$port/?token=$token" "${GCS_ARTIFACTS:-out/bench-gcs}" "$seconds"
