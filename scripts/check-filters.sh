#!/usr/bin/env bash
# Cross-check of lidarnav-filters against PCL 1.13 (Debian libpcl-dev) on clouds other than the
# committed goldens: synthetic labelled VLP-16 revolutions, a lidarnav-sim revolution and the real
# room scan. Compiles scripts/pcl_filters_bench.cpp, has PCL write its VoxelGrid /
# StatisticalOutlierRemoval / SACSegmentation outputs, and compares (examples/check_against.rs).
# Skips clearly when PCL cannot be installed or built. Exit 1 only on a real mismatch.
set -u
cd "$(dirname "$0")/.."
skip() { echo "SKIP: $*"; exit 0; }
if ! pkg-config --exists pcl_filters 2>/dev/null; then
  (apt-get install -y -qq libpcl-dev g++ pkg-config >/dev/null 2>&1 \
    || { apt-get update -qq >/dev/null 2>&1 && apt-get install -y -qq libpcl-dev g++ pkg-config >/dev/null 2>&1; }) \
    || skip "libpcl-dev cannot be installed here"
fi
pkg-config --exists pcl_filters 2>/dev/null || skip "libpcl-dev not found after install"
T=${CARGO_TARGET_DIR:-target}
W=$(mktemp -d)
trap 'rm -rf "$W"' EXIT
echo "building the PCL harness"
g++ -O1 -std=c++17 scripts/pcl_filters_bench.cpp -o "$W/pcl_filters_bench" \
  $(pkg-config --cflags --libs pcl_io pcl_filters pcl_segmentation pcl_sample_consensus) \
  >"$W/gxx.log" 2>&1 || { tail -20 "$W/gxx.log"; skip "the PCL harness does not compile here"; }
cargo build -q -p lidarnav-filters --example ground_scenes --example check_against \
  || { echo "FAIL: cargo build"; exit 1; }
"$T/debug/examples/ground_scenes" --out "$W/scenes" >/dev/null || { echo "FAIL: scene export"; exit 1; }
status=0
for cloud in "$W/scenes/slope10_s1.pcd" "$W/scenes/rough_s2.pcd" "$W/scenes/sim_slope10_s1.pcd" test-data/pcl/room_scan.pcd; do
  echo "== $cloud"
  out="$W/pcl_$(basename "$cloud" .pcd)"
  mkdir -p "$out"
  "$W/pcl_filters_bench" dump "$cloud" "$out" || { echo "FAIL: PCL harness on $cloud"; exit 1; }
  "$T/debug/examples/check_against" "$cloud" "$out" || status=1
done
[ $status -eq 0 ] && echo "check-filters: all outputs identical to PCL" || echo "check-filters: MISMATCH"
exit $status
