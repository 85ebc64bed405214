#!/usr/bin/env bash
# Cross-checks the test autopilot (crates/sitl, lidarnav-testpilot) against pymavlink 2.4.50,
# the library MAVProxy is built on, as the ground station: mode names, AUTOPILOT_VERSION,
# mission upload with pymavlink's waypoint loader and download back, arming, GUIDED velocity +
# yaw-rate targets and their 3 s time-out, AUTO with MISSION_ITEM_REACHED — with the physics
# backend (lidarnav-physics) behind it. Prints "SKIP: <why>" and exits 0 when pymavlink
# cannot be installed.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-target}"

if ! python3 -c 'import pymavlink' 2>/dev/null; then
  pip install -q pymavlink==2.4.50 >/dev/null 2>&1 || true
fi
if ! python3 -c 'from pymavlink import mavutil, mavwp' 2>/dev/null; then
  echo "SKIP: pymavlink 2.4.50 cannot be installed here (pip install pymavlink==2.4.50 failed)"
  exit 0
fi

cargo build -q -p lidarnav-sitl --bins
bin="$CARGO_TARGET_DIR/debug"
free_port() { python3 -c 'import socket; s=socket.socket(socket.AF_INET, socket.SOCK_DGRAM); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }
phys=$(free_port); gcs=$(free_port); comp=$(free_port)
"$bin/lidarnav-physics" --bind "127.0.0.1:$phys" >/dev/null &
p1=$!
"$bin/lidarnav-testpilot" --link "udpin:127.0.0.1:$comp" --link "udpin:127.0.0.1:$gcs" \
  --physics "127.0.0.1:$phys" --max-runtime 90 >/dev/null &
p2=$!
trap 'kill $p1 $p2 2>/dev/null || true' EXIT
sleep 0.5
python3 scripts/gcs_pymavlink.py "udpout:127.0.0.1:$gcs"
