#!/usr/bin/env bash
# Side-by-side insertion throughput: liboctomap 1.9.7 (scripts/octree_harness.cpp, the same
# insertPointCloud calls as graph2tree, timed without file I/O, best of N) against
# `lidarnav map` (best of N, --threads 1 and 2) on the same ScanGraph, at 0.2 / 0.1 / 0.05 m
# with the reference sensor model (hit 0.63, miss 0.4, clamping 0.12-0.97, max range 60 m).
# Both write .bt files which are compared byte for byte. Single-threaded figures are CPU
# time (the machine may be shared); the 2-thread figure is wall-clock time. Then the VLP-16 real-time factor.
# usage: scripts/bench-octree.sh [GRAPH] [REPEATS]
set -u
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
WORK="$(mktemp -d)"
trap 'rm -rf "$WORK"' EXIT
REPEATS="${2:-3}"
if [ -n "${1:-}" ]; then cp "$1" "$WORK/in.graph"; else gzip -dc "$ROOT/test-data/octomap/scan_dat.graph.gz" > "$WORK/in.graph"; fi

if [ ! -f /usr/include/octomap/octomap.h ]; then
  (apt-get install -y liboctomap-dev g++ >/dev/null 2>&1 ||
    { apt-get update >/dev/null 2>&1 && apt-get install -y liboctomap-dev g++ >/dev/null 2>&1; }) || true
fi
if ! g++ -O2 -std=c++17 "$ROOT/scripts/octree_harness.cpp" -o "$WORK/harness" -loctomap -loctomath 2>/dev/null; then
  echo "SKIP: liboctomap-dev / g++ not available"
  exit 0
fi
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$ROOT/target}"
LN="${LIDARNAV_BIN:-}"   # a prebuilt binary may be given; otherwise build it
if [ -z "$LN" ]; then
  (cd "$ROOT" && cargo build --release -q -p lidarnav) || { echo "FAIL: build"; exit 1; }
  LN="$CARGO_TARGET_DIR/release/lidarnav"
fi
(cd "$ROOT" && cargo build --release -q -p lidarnav-octree --example vlp16_rtf) || { echo "FAIL: build"; exit 1; }

printf "%-6s %14s %14s %14s %9s %9s %s\n" res "octomap pts/s" "ours-1t pts/s" "ours-2t pts/s" "ratio-1t" "ratio-2t" "bytes"
for res in 0.2 0.1 0.05; do
  ref=$("$WORK/harness" -i "$WORK/in.graph" -res $res -m 60 -sensor 0.4 0.63 -clamping 0.12 0.97 -repeat "$REPEATS" -bt "$WORK/ref.bt" 2>/dev/null | tail -1)
  pts=$(echo "$ref" | sed 's/.*"points":\([0-9]*\).*/\1/')
  tref=$(echo "$ref" | sed 's/.*"cpu_seconds_min":\([0-9.e-]*\).*/\1/')
  best() { # threads
    local b=""
    for i in $(seq "$REPEATS"); do
      FIELD=seconds_insert; [ "$1" = 1 ] && FIELD=cpu_seconds_insert
      t=$("$LN" --json map --graph "$WORK/in.graph" -o "$WORK/ours$1.bt" --res $res --max-range 60 --prob-hit 0.63 --prob-miss 0.4 --clamp 0.12 0.97 --threads "$1" | sed -n "s/.*\"$FIELD\": \([0-9.e-]*\).*/\1/p")
      if [ -z "$b" ] || awk "BEGIN{exit !($t < $b)}"; then b=$t; fi
    done
    echo "$b"
  }
  t1=$(best 1); t2=$(best 2)
  same="identical"
  cmp -s "$WORK/ref.bt" "$WORK/ours1.bt" || same="DIFFER(1t)"
  cmp -s "$WORK/ref.bt" "$WORK/ours2.bt" || same="DIFFER(2t)"
  awk -v p="$pts" -v a="$tref" -v b="$t1" -v c="$t2" -v r="$res" -v s="$same" 'BEGIN{printf "%-6s %14.0f %14.0f %14.0f %8.1fx %8.1fx %s\n", r, p/a, p/b, p/c, a/b, a/c, s}'
done
echo
echo "VLP-16 stream (16 x 1800 beams/rev, 10 Hz, 60 m range) into a 0.1 m map, 50 revolutions = 5 s of data:"
"$CARGO_TARGET_DIR/release/examples/vlp16_rtf" 50 1 0.1
"$CARGO_TARGET_DIR/release/examples/vlp16_rtf" 50 2 0.1
