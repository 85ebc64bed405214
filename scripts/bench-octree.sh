#!/usr/bin/env bash
# Side-by-side insertion throughput: liboctomap 1.9.7 (scripts/octree_harness.cpp, the same
# insertPointCloud calls as graph2tree) against lidarnav-octree (the `insert_graph` example,
# the harness's Rust twin: the same calls as `lidarnav map --graph`) on the same ScanGraph,
# at 0.2 / 0.1 / 0.05 m with the reference sensor model (hit 0.63, miss 0.4, clamping
# 0.12-0.97, max range 60 m). Both sides time the insertion alone (no file I/O) with the
# process CPU clock (clock_gettime; the machine may be shared, so CPU time, not wall time),
# and both write .bt files that are compared byte for byte (also those of `lidarnav map`).
#
# Two like-for-like comparisons, both reported:
#   cold  = best of N separate processes, one insertion each (`-repeat 1`): first-touch
#           page faults, cold caches and predictors, on both sides;
#   warm  = best of N insertions in ONE process (`-repeat N`, fresh tree each time; the
#           allocator, caches and predictors are warm after the first), on both sides.
# Then `lidarnav map` itself (the product command, best of N processes, wall clock of the
# insertion) with --threads 1 and 2: the thread gain compares their wall-clock times, and
# "2t cpu" is the CPU time of all threads with -threads 2 over -threads 1 (insert_graph,
# cold, precise clock; a wall gain needs a second core that other jobs leave free, so the
# load average is printed first). "warm-1t/2t" and "warm gain": insert_graph's wall clock,
# best of N insertions in one process, -threads 1 and 2 (its 2-thread .bt compared too).
# Last, the VLP-16 real-time factor.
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
(cd "$ROOT" && cargo build --release -q -p lidarnav-octree --example vlp16_rtf --example insert_graph) || { echo "FAIL: build"; exit 1; }
OURS="$CARGO_TARGET_DIR/release/examples/insert_graph"

echo "commit $(git -C "$ROOT" rev-parse --short HEAD 2>/dev/null || echo '?'), load average: $(cut -d' ' -f1-3 /proc/loadavg) on $(nproc) cores, best of $REPEATS"
printf "%-5s %9s %9s %7s  %9s %9s %7s  %10s %10s %8s %7s  %9s %9s %8s %s\n" res "omap cold" "ours cold" ratio "omap warm" "ours warm" ratio "map-1t wall" "map-2t wall" "2t gain" "2t cpu" "warm-1t" "warm-2t" "warm gain" "bytes"
field() { sed -n "s/.*\"$1\":\([0-9.e-]*\).*/\1/p"; }
minof() { sort -g | head -1; }
for res in 0.2 0.1 0.05; do
  opts=(-i "$WORK/in.graph" -res $res -m 60 -sensor 0.4 0.63 -clamping 0.12 0.97)
  same="identical"
  # cold: one insertion per process, best of N processes (each side writes its .bt once)
  oc=$(for i in $(seq "$REPEATS"); do "$WORK/harness" "${opts[@]}" -repeat 1 -bt "$WORK/ref.bt" 2>/dev/null | tail -1 | field cpu_seconds_min; done | minof)
  pts=$("$WORK/harness" "${opts[@]}" -repeat 1 2>/dev/null | tail -1 | field points)
  uc=$(for i in $(seq "$REPEATS"); do "$OURS" "${opts[@]}" -repeat 1 -bt "$WORK/ours.bt" | field cpu_seconds_min; done | minof)
  cmp -s "$WORK/ref.bt" "$WORK/ours.bt" || same="DIFFER(insert_graph)"
  # warm: N insertions in one process, best of them
  ow=$("$WORK/harness" "${opts[@]}" -repeat "$REPEATS" 2>/dev/null | tail -1 | field cpu_seconds_min)
  uw=$("$OURS" "${opts[@]}" -repeat "$REPEATS" -bt "$WORK/oursw.bt" | field cpu_seconds_min)
  cmp -s "$WORK/ref.bt" "$WORK/oursw.bt" || same="DIFFER(warm)"
  # the map command, --threads 1 and 2 (wall clock of its insertion)
  mapw() {
    for i in $(seq "$REPEATS"); do
      "$LN" --json map --graph "$WORK/in.graph" -o "$WORK/map$1.bt" --res $res --max-range 60 --prob-hit 0.63 --prob-miss 0.4 --clamp 0.12 0.97 --threads "$1" | sed -n 's/.*"seconds_insert": \([0-9.e-]*\).*/\1/p'
    done | minof
  }
  w1=$(mapw 1); w2=$(mapw 2)
  cmp -s "$WORK/ref.bt" "$WORK/map1.bt" || same="DIFFER(map 1t)"
  cmp -s "$WORK/ref.bt" "$WORK/map2.bt" || same="DIFFER(map 2t)"
  c2=$(for i in $(seq "$REPEATS"); do "$OURS" "${opts[@]}" -repeat 1 -threads 2 | field cpu_seconds_min; done | minof)
  # warm thread gain: wall clock, best of N insertions in one process, 1 and 2 threads
  g1=$("$OURS" "${opts[@]}" -repeat "$REPEATS" -threads 1 | field seconds_min)
  g2=$("$OURS" "${opts[@]}" -repeat "$REPEATS" -threads 2 -bt "$WORK/ours2w.bt" | field seconds_min)
  cmp -s "$WORK/ref.bt" "$WORK/ours2w.bt" || same="DIFFER(warm 2t)"
  awk -v p="$pts" -v oc="$oc" -v uc="$uc" -v ow="$ow" -v uw="$uw" -v w1="$w1" -v w2="$w2" -v c2="$c2" -v g1="$g1" -v g2="$g2" -v r="$res" -v s="$same" \
    'BEGIN{printf "%-5s %8.2fms %8.2fms %6.1fx  %8.2fms %8.2fms %6.1fx  %9.2fms %9.2fms %7.2fx %6.2fx  %7.2fms %7.2fms %8.2fx %s\n", r, oc*1e3, uc*1e3, oc/uc, ow*1e3, uw*1e3, ow/uw, w1*1e3, w2*1e3, w1/w2, c2/uc, g1*1e3, g2*1e3, g1/g2, s}'
  awk -v p="$pts" -v oc="$oc" -v uc="$uc" -v ow="$ow" -v uw="$uw" -v r="$res" \
    'BEGIN{printf "      points/CPU-s: octomap cold %.0f, ours cold %.0f; octomap warm %.0f, ours warm %.0f\n", p/oc, p/uc, p/ow, p/uw}'
done
echo
echo "VLP-16 stream (16 x 1800 beams/rev, 10 Hz, 60 m range) into a 0.1 m map, 50 revolutions = 5 s of data:"
"$CARGO_TARGET_DIR/release/examples/vlp16_rtf" 50 1 0.1
"$CARGO_TARGET_DIR/release/examples/vlp16_rtf" 50 2 0.1
