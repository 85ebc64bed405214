#!/usr/bin/env bash
# Cross-check of `lidarnav collide` against FCL 0.7.0 (Debian libfcl-dev) on park.bt, run in one
# go through the small harness scripts/fcl_bench.cpp:
#  - discrete: all 100 000 box poses of test-data/fcl must get FCL's verdict (0 mismatches);
#  - continuous: on 2 000 motions, wherever FCL sampled every 5 mm finds a collision, lidarnav's
#    exact swept check must find one too (it may find more: collisions between samples).
# Prints "SKIP: <why>" and exits 0 when the peer cannot be installed or built.
set -u
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
WORK="$(mktemp -d)"
trap 'rm -rf "$WORK"' EXIT

build_peer() {
  g++ -O2 -std=c++17 -I/usr/include/eigen3 "$ROOT/scripts/fcl_bench.cpp" -o "$WORK/fcl_bench" \
    -lfcl -lccd -loctomap -loctomath 2>"$WORK/gxx.log"
}
if ! build_peer; then
  (apt-get install -y libfcl-dev liboctomap-dev libeigen3-dev g++ >/dev/null 2>&1 ||
    { apt-get update >/dev/null 2>&1 && apt-get install -y libfcl-dev liboctomap-dev libeigen3-dev g++ >/dev/null 2>&1; }) || true
  if ! build_peer; then
    echo "SKIP: FCL harness cannot be built (libfcl-dev / g++ unavailable): $(head -c 300 "$WORK/gxx.log")"
    exit 0
  fi
fi

export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$ROOT/target}"
LN="${LIDARNAV_BIN:-}"
if [ -z "$LN" ]; then
  (cd "$ROOT" && cargo build --release -q -p lidarnav) || { echo "FAIL: cannot build lidarnav"; exit 1; }
  LN="$CARGO_TARGET_DIR/release/lidarnav"
fi

MAP="$ROOT/test-data/fcl/park.bt"
gzip -dc "$ROOT/test-data/fcl/park_small_discrete.txt.gz" | awk '!/^#/{print $2, $3, $4, $5}' > "$WORK/disc.txt"
gzip -dc "$ROOT/test-data/fcl/park_small_continuous.txt.gz" | awk '!/^#/ && n < 2000 {print $2, $3, $4, $5, $6, $7, 0.3; n++}' > "$WORK/cont.txt"

"$WORK/fcl_bench" "$MAP" "$WORK/disc.txt" "$WORK/fcl_disc.out" discrete 0.4 0.3 0.6 2>/dev/null || { echo "FAIL: FCL harness failed"; exit 1; }
"$LN" --quiet collide "$MAP" --box 0.4 0.3 0.6 --queries "$WORK/disc.txt" -o "$WORK/ln_disc.out" || { echo "FAIL: lidarnav collide failed"; exit 1; }
mism=$(paste -d' ' <(grep -v '^#' "$WORK/fcl_disc.out" | awk '{print $NF}') <(grep -v '^#' "$WORK/ln_disc.out" | awk '{print $NF}') |
  awk '$1 != $2 {d++} END {print d + 0}')
n=$(grep -vc '^#' "$WORK/ln_disc.out")
echo "discrete: $n queries, $mism verdicts differ from FCL"

"$WORK/fcl_bench" "$MAP" "$WORK/cont.txt" "$WORK/fcl_cont.out" continuous 0.4 0.3 0.6 step:0.005 2>/dev/null || { echo "FAIL: FCL harness failed"; exit 1; }
"$LN" --quiet collide "$MAP" --box 0.4 0.3 0.6 --queries "$WORK/cont.txt" --continuous -o "$WORK/ln_cont.out" || { echo "FAIL: lidarnav collide --continuous failed"; exit 1; }
read -r missed extra hits < <(paste -d' ' <(grep -v '^#' "$WORK/fcl_cont.out" | awk '{print $NF}') <(grep -v '^#' "$WORK/ln_cont.out" | awk '{print $NF}') |
  awk '$1 == 1 {h++} $1 == 1 && $2 == 0 {m++} $1 == 0 && $2 == 1 {e++} END {print m + 0, e + 0, h + 0}')
echo "continuous: FCL at 5 mm finds $hits collisions in 2000 motions; lidarnav misses $missed, finds $extra more"

if [ "$n" -ne 100000 ] || [ "$mism" -ne 0 ] || [ "$missed" -ne 0 ]; then
  echo "FAIL: collision verdicts disagree with FCL"
  exit 1
fi
echo "OK: collision checks agree with FCL 0.7.0"
