#!/usr/bin/env bash
# The Foxglove stream against Foxglove's own client library: @foxglove/ws-protocol (the
# protocol's reference TypeScript implementation, npm) over `ws`, in Node, connects to
# `lidarnav demo --foxglove` at real-time speed, checks serverInfo and the advertised channels
# (names, schemas, encodings), subscribes to every channel and decodes what arrives (a pose in
# frame `map`, stamps equal to the frames' log times, points and map clouds), then prints the
# stream's bytes/s per topic as JSON. Usage: check-foxglove.sh [SECONDS] (default 20).
# SKIPs (exit 0) when Node or the npm packages cannot be had; exits non-zero on a failed check.
set -u
cd "$(dirname "$0")/.."
seconds="${1:-20}"
peer="${FOXGLOVE_PEER_DIR:-${TMPDIR:-/tmp}/lidarnav-foxglove-peer}"
have() { [ -d "$peer/node_modules/@foxglove/ws-protocol" ] && [ -d "$peer/node_modules/ws" ]; }
command -v node >/dev/null 2>&1 || { echo "SKIP: no node"; exit 0; }
if ! have; then
  mkdir -p "$peer"
  (cd "$peer" && npm install --silent --no-audit --no-fund --no-save \
    "@foxglove/ws-protocol@0.8.0" "ws@8.23.0" >/dev/null 2>&1) || true
fi
have || { echo "SKIP: @foxglove/ws-protocol and ws (npm) not installable (no network?)"; exit 0; }
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$PWD/target}"
bin="${LIDARNAV_BIN:-}"
if [ -z "$bin" ]; then
  cargo build -q -p lidarnav || { echo "build failed"; exit 1; }
  bin="$CARGO_TARGET_DIR/debug/lidarnav"
fi
tmp=$(mktemp -d)
port=$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
token=$(python3 -c 'import secrets; print(secrets.token_hex(16))')
LIDARNAV_FOXGLOVE_TOKEN="$token" "$bin" -q demo --foxglove "127.0.0.1:$port" --max-time 240 \
  -o "$tmp/demo" > "$tmp/demo.log" 2>&1 &
demo=$!
cleanup() { kill "$demo" 2>/dev/null; wait "$demo" 2>/dev/null; rm -rf "$tmp"; }
trap cleanup EXIT
for _ in $(seq 100); do
  grep -q 'foxglove: ws' "$tmp/demo.log" && break
  kill -0 "$demo" 2>/dev/null || { echo "lidarnav demo --foxglove ended early:"; cat "$tmp/demo.log"; exit 1; }
  sleep 0.2
done
url="ws://127.0.0.1:$port/?token=$token"
NODE_PATH="$peer/node_modules" node scripts/foxglove_peer.cjs "$url" "$seconds"
rc=$?
if [ $rc -eq 0 ]; then
  echo "ok: @foxglove/ws-protocol 0.8.0 received and decoded the live demo"
else
  echo "--- lidarnav demo log"; tail -20 "$tmp/demo.log"
fi
exit $rc
