#!/usr/bin/env bash
# Browser test of the ground station: headless Chromium (Debian's `chromium`, driven by
# Playwright for Python with the system browser) against `lidarnav demo --gcs` at real-time
# speed: the page loads, the rover moves and the map grows on screen, pause holds and resume
# continues, a waypoint added by a click reaches the agent and the rover drives to it, stop
# stops it. Screenshots go to $GCS_ARTIFACTS (default out/check-gcs). SKIPs (exit 0) when
# Chromium or Playwright cannot be installed; exits non-zero on a failed check.
set -u
cd "$(dirname "$0")/.."
have() { [ -x /usr/bin/chromium ] && python3 -c 'import playwright.sync_api' 2>/dev/null; }
if ! have; then
  [ -x /usr/bin/chromium ] || { apt-get install -y chromium >/dev/null 2>&1 || { apt-get update >/dev/null 2>&1 && apt-get install -y chromium >/dev/null 2>&1; }; } || true
  python3 -c 'import playwright.sync_api' 2>/dev/null || python3 -m pip install -q "playwright==1.66.1" >/dev/null 2>&1 || true
fi
if ! have; then
  echo "SKIP: chromium (apt) or playwright (pip) not installable (no network?)"; exit 0
fi
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$PWD/target}"
bin="${LIDARNAV_BIN:-}"
if [ -z "$bin" ]; then
  cargo build -q -p lidarnav || { echo "build failed"; exit 1; }
  bin="$CARGO_TARGET_DIR/debug/lidarnav"
fi
out="${GCS_ARTIFACTS:-out/check-gcs}"
mkdir -p "$out"
tmp=$(mktemp -d)
port=$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
token=$(python3 -c 'import secrets; print(secrets.token_hex(16))')
LIDARNAV_GCS_TOKEN="$token" "$bin" -q demo --gcs "127.0.0.1:$port" --max-time 240 -o "$tmp/demo" \
  > "$tmp/demo.log" 2>&1 &
demo=$!
cleanup() { kill "$demo" 2>/dev/null; wait "$demo" 2>/dev/null; rm -rf "$tmp"; }
trap cleanup EXIT
for _ in $(seq 100); do
  grep -q 'ground station: http' "$tmp/demo.log" && break
  kill -0 "$demo" 2>/dev/null || { echo "lidarnav demo --gcs ended early:"; cat "$tmp/demo.log"; exit 1; }
  sleep 0.2
done
url="http://127.0.0.1:$port/?token=$token"
python3 scripts/gcs_browser.py demo "$url" "$out"
rc=$?
[ $rc -eq 0 ] || { echo "--- lidarnav demo log"; tail -20 "$tmp/demo.log"; }
exit $rc
