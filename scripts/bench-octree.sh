#!/usr/bin/env bash
# Side-by-side insertion throughput: liboctomap 1.9.7 (scripts/octree_harness.cpp, the same
# insertPointCloud calls as graph2tree, timed without file I/O, best of N) against
# `lidarnav map` (best of N, --threads 1 and 2) on the same ScanGraph, at 0.2 / 0.1 / 0.05 m
# with the reference sensor model (hit 0.63, miss 0.4, clamping 0.12-0.97, max range 60 m).
# Both write .bt files which are compared byte for byte. Throughput is points per CPU-second
# of the insertion (the machine may be shared); the thread gain compares wall-clock times of
# --threads 1 and --threads 2 in the same run, and "2t cpu" is the CPU time of all threads
# with --threads 2 over that of --threads 1 (the parallel path's overhead; a wall gain needs
# a second core that other jobs leave free, so the load average is printed first). Then the
# VLP-16 real-time factor.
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

echo "load average: $(cut -d' ' -f1-3 /proc/loadavg) on $(nproc) cores"
printf "%-5s %13s %13s %8s %13s %13s %11s %8s %s\n" res "octomap cpu/s" "ours-1t cpu/s" ratio "ours-1t wall" "ours-2t wall" "2t gain" "2t cpu" "bytes"
for res in 0.2 0.1 0.05; do
  ref=$("$WORK/harness" -i "$WORK/in.graph" -res $res -m 60 -sensor 0.4 0.63 -clamping 0.12 0.97 -repeat "$REPEATS" -bt "$WORK/ref.bt" 2>/dev/null | tail -1)
  pts=$(echo "$ref" | sed 's/.*"points":\([0-9]*\).*/\1/')
  tref=$(echo "$ref" | sed 's/.*"cpu_seconds_min":\([0-9.e-]*\).*/\1/')
  best() { # threads field
    local b=""
    for i in $(seq "$REPEATS"); do
      t=$("$LN" --json map --graph "$WORK/in.graph" -o "$WORK/ours$1.bt" --res $res --max-range 60 --prob-hit 0.63 --prob-miss 0.4 --clamp 0.12 0.97 --threads "$1" | sed -n "s/.*\"$2\": \([0-9.e-]*\).*/\1/p")
      if [ -z "$b" ] || awk "BEGIN{exit !($t < $b)}"; then b=$t; fi
    done
    echo "$b"
  }
  c1=$(best 1 cpu_seconds_insert); w1=$(best 1 seconds_insert); w2=$(best 2 seconds_insert)
  c2=$(best 2 cpu_seconds_insert)
  same="identical"
  cmp -s "$WORK/ref.bt" "$WORK/ours1.bt" || same="DIFFER(1t)"
  cmp -s "$WORK/ref.bt" "$WORK/ours2.bt" || same="DIFFER(2t)"
  awk -v p="$pts" -v a="$tref" -v c="$c1" -v w="$w1" -v x="$w2" -v d="$c2" -v r="$res" -v s="$same" 'BEGIN{printf "%-5s %13.0f %13.0f %7.1fx %11.4f s %11.4f s %10.2fx %7.2fx %s\n", r, p/a, p/c, a/c, w, x, w/x, d/c, s}'
done
echo
echo "VLP-16 stream (16 x 1800 beams/rev, 10 Hz, 60 m range) into a 0.1 m map, 50 revolutions = 5 s of data:"
"$CARGO_TARGET_DIR/release/examples/vlp16_rtf" 50 1 0.1
"$CARGO_TARGET_DIR/release/examples/vlp16_rtf" 50 2 0.1
