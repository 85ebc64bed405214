#!/usr/bin/env bash
# Cross-check of `lidarnav map` against OctoMap 1.9.7 (Debian octomap-tools / liboctomap-dev):
# generates cases with graph2tree (and, for lazy evaluation, the small liboctomap harness
# scripts/octree_harness.cpp), runs lidarnav on the same inputs and compares bytes with cmp.
# Covers: multi-scan accumulation, clamping, max-range truncation, discretize, lazy
# evaluation, default and reference sensor models, 0.05 / 0.1 / 0.2 m, --threads 2.
# Prints "SKIP: <why>" and exits 0 when the peer cannot be installed.
set -u
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
WORK="$(mktemp -d)"
trap 'rm -rf "$WORK"' EXIT

if ! command -v graph2tree >/dev/null 2>&1 || ! command -v log2graph >/dev/null 2>&1; then
  (apt-get install -y octomap-tools liboctomap-dev g++ >/dev/null 2>&1 ||
    { apt-get update >/dev/null 2>&1 && apt-get install -y octomap-tools liboctomap-dev g++ >/dev/null 2>&1; }) || true
fi
if ! command -v graph2tree >/dev/null 2>&1 || ! command -v log2graph >/dev/null 2>&1; then
  echo "SKIP: octomap-tools (graph2tree, log2graph) not installable here"
  exit 0
fi
HARNESS=""
if g++ -O2 -std=c++17 "$ROOT/scripts/octree_harness.cpp" -o "$WORK/octree_harness" -loctomap -loctomath 2>/dev/null; then
  HARNESS="$WORK/octree_harness"
else
  echo "note: liboctomap-dev/g++ unavailable, lazy-evaluation cases skipped"
fi

export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$ROOT/target}"
LN="${LIDARNAV_BIN:-}"   # a prebuilt binary may be given; otherwise build it
if [ -z "$LN" ]; then
  (cd "$ROOT" && cargo build --release -q -p lidarnav) || { echo "FAIL: cannot build lidarnav"; exit 1; }
  LN="$CARGO_TARGET_DIR/release/lidarnav"
fi

# inputs: the two OctoMap test graphs and a 6-scan synthetic graph made by log2graph
gzip -dc "$ROOT/test-data/octomap/scan_dat.graph.gz" > "$WORK/dat.graph"
gzip -dc "$ROOT/test-data/octomap/spherical_scan.graph.gz" > "$WORK/sph.graph"
awk 'BEGIN {
  pi = 3.14159265358979;
  for (s = 0; s < 6; s++) {
    printf "NODE %.3f %.3f %.3f %.4f %.4f %.4f\n", 0.3*s, 0.1*s, 0.05*s, 0.02*s, 0.01*s, 0.3*s;
    for (az = 0; az < 360; az += 2) for (el = -30; el <= 30; el += 2) {
      a = az*pi/180; e = el*pi/180;
      dx = cos(e)*cos(a); dy = cos(e)*sin(a); dz = sin(e);
      r = 1e9;
      if (dx != 0) { t = 9/ (dx<0?-dx:dx); if (t < r) r = t }
      if (dy != 0) { t = 5/ (dy<0?-dy:dy); if (t < r) r = t }
      if (dz != 0) { t = 2/ (dz<0?-dz:dz); if (t < r) r = t }
      printf "%.4f %.4f %.4f\n", r*dx, r*dy, r*dz;
    }
  }
}' > "$WORK/multi.log"
log2graph "$WORK/multi.log" "$WORK/multi.graph" >/dev/null 2>&1 || { echo "FAIL: log2graph"; exit 1; }

pass=0; fail=0
compare() { # name ours theirs
  if cmp -s "$2" "$3"; then pass=$((pass+1)); echo "ok   $1"; else fail=$((fail+1)); echo "FAIL $1: $(cmp "$2" "$3" 2>&1 | head -1)"; fi
}
# case: name graph res "graph2tree opts" "lidarnav opts"
g2t_case() {
  local name=$1 graph=$2 res=$3 gopts=$4 lopts=$5
  graph2tree -i "$WORK/$graph.graph" -o "$WORK/$name.ref.bt" -res "$res" $gopts >/dev/null 2>&1 || { fail=$((fail+1)); echo "FAIL $name: graph2tree failed"; return; }
  "$LN" -q map --graph "$WORK/$graph.graph" -o "$WORK/$name.bt" --ot "$WORK/$name.ot" --res "$res" $lopts || { fail=$((fail+1)); echo "FAIL $name: lidarnav failed"; return; }
  compare "$name .bt" "$WORK/$name.bt" "$WORK/$name.ref.bt"
  compare "$name .ot" "$WORK/$name.ot" "$WORK/$name.ref.bt.ot"
}
REFS="-sensor 0.4 0.63 -clamping 0.12 0.97"
REFL="--prob-hit 0.63 --prob-miss 0.4 --clamp 0.12 0.97"
g2t_case multi_def_r0.2      multi 0.2  ""                       ""
g2t_case multi_def_r0.1      multi 0.1  ""                       ""
g2t_case multi_ref_r0.1_mr6  multi 0.1  "$REFS -m 6"             "$REFL --max-range 6"
g2t_case multi_clamp_r0.2    multi 0.2  "-sensor 0.4 0.58 -clamping 0.45 0.6"  "--prob-hit 0.58 --prob-miss 0.4 --clamp 0.45 0.6"
g2t_case multi_disc_r0.1     multi 0.1  "$REFS -discretize"      "$REFL --discretize"
g2t_case multi_disc_mr5      multi 0.2  "$REFS -discretize -m 5" "$REFL --discretize --max-range 5"
g2t_case multi_threads2      multi 0.05 "$REFS -m 60"            "$REFL --max-range 60 --threads 2"
g2t_case dat_ref_r0.05       dat   0.05 "$REFS -m 60"            "$REFL --max-range 60"
g2t_case dat_def_r0.1_mr10   dat   0.1  "-m 10"                  "--max-range 10"
g2t_case sph_ref_r0.1_disc   sph   0.1  "$REFS -discretize"      "$REFL --discretize"

if [ -n "$HARNESS" ]; then
  lazy_case() {
    local name=$1 graph=$2 res=$3 hopts=$4 lopts=$5
    "$HARNESS" -i "$WORK/$graph.graph" -res "$res" $hopts -lazy -bt "$WORK/$name.ref.bt" -ot "$WORK/$name.ref.ot" >/dev/null 2>&1 || { fail=$((fail+1)); echo "FAIL $name: harness failed"; return; }
    "$LN" -q map --graph "$WORK/$graph.graph" -o "$WORK/$name.bt" --ot "$WORK/$name.ot" --res "$res" --lazy $lopts || { fail=$((fail+1)); echo "FAIL $name: lidarnav failed"; return; }
    compare "$name .bt" "$WORK/$name.bt" "$WORK/$name.ref.bt"
    compare "$name .ot" "$WORK/$name.ot" "$WORK/$name.ref.ot"
  }
  lazy_case multi_lazy_r0.1     multi 0.1 "$REFS -m 60" "$REFL --max-range 60"
  lazy_case multi_lazy_clamp    multi 0.2 "-sensor 0.4 0.58 -clamping 0.45 0.6" "--prob-hit 0.58 --prob-miss 0.4 --clamp 0.45 0.6"
  lazy_case dat_lazy_disc_r0.2  dat   0.2 "$REFS -m 60 -discretize" "$REFL --max-range 60 --discretize"
fi

# .bt -> .ot conversion against OctoMap's convert_octree
cp "$ROOT/test-data/octomap/geb079.bt" "$WORK/geb079.bt"
if command -v convert_octree >/dev/null 2>&1; then
  if convert_octree "$WORK/geb079.bt" "$WORK/geb079.ref.ot" >/dev/null 2>&1; then
    "$LN" -q convert "$WORK/geb079.bt" "$WORK/geb079.ot"
    compare "convert geb079.bt -> .ot" "$WORK/geb079.ot" "$WORK/geb079.ref.ot"
  fi
fi

echo "check-octree: $pass passed, $fail failed"
[ "$fail" -eq 0 ]
