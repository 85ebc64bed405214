#!/usr/bin/env bash
# Side-by-side for car-like planning: lidarnav plan --car reeds-shepp|dubins|straight (informed
# RRT*) vs OMPL 1.5's RRT* in its ReedsSheppStateSpace (Debian libompl-dev, harness
# scripts/ompl_bench.cpp `rrtstar-rs`, FCL box-vs-OcTree validity) at TIME s per pair on the same
# three planning scenes and pairs as scripts/bench-planning.sh (park with the 20 OMPL reference
# pairs; `scene:clutter:1`, `scene:maze:1` with 20 pairs from `lidarnav plan --make-pairs`),
# turning radius 0.32 / tan 30° ≈ 0.554 m, box 0.4 x 0.3 x 0.6 m at its centre.
# Prints per map and planner: solved pairs, median length driven (reverse included) over the
# solved pairs, the same median over the pairs both lidarnav reeds-shepp and OMPL solved, and
# the median time to the first solution.
# Usage: scripts/bench-planning-car.sh [TIME]   (LIDARNAV_BIN=... to use a prebuilt binary)
set -eu
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
T="${1:-0.5}"
WORK="${BENCH_WORK:-$(mktemp -d)}"
CXX="g++ -O2 -std=c++17 -I/usr/include/eigen3 -I/usr/include/ompl-1.5"
LIBS="-lompl -lfcl -lccd -loctomap -loctomath -lboost_serialization -lboost_filesystem -lboost_system -lpthread"
if ! $CXX "$ROOT/scripts/ompl_bench.cpp" -o "$WORK/ompl_bench" $LIBS 2>/dev/null; then
  apt-get install -y libompl-dev libfcl-dev liboctomap-dev libeigen3-dev g++ >/dev/null 2>&1 ||
    { apt-get update >/dev/null && apt-get install -y libompl-dev libfcl-dev liboctomap-dev libeigen3-dev g++ >/dev/null; }
  $CXX "$ROOT/scripts/ompl_bench.cpp" -o "$WORK/ompl_bench" $LIBS
fi
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$ROOT/target}"
LN="${LIDARNAV_BIN:-}"
if [ -z "$LN" ]; then
  (cd "$ROOT" && cargo build --release -q -p lidarnav)
  LN="$CARGO_TARGET_DIR/release/lidarnav"
fi
awk '!/^#/{print $3, $4, $5, $6, $7, $12}' "$ROOT/test-data/planning/park_pairs.txt" > "$WORK/park_pairs.txt"
for s in clutter maze; do
  "$LN" --quiet plan "scene:$s:1" --make-pairs 20 --seed 7 --dump-voxels "$WORK/$s.voxels.txt" > "$WORK/${s}_pairs.txt"
done
summ() {
  python3 - "$@" <<'PY'
import json, statistics, sys
name, path, peer_a, peer_b = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4]
load = lambda p: [json.loads(l) for l in open(p)]
r = load(path)
both = {x["id"] for x in load(peer_a) if x["success"]} & {x["id"] for x in load(peer_b) if x["success"]}
ok = [x for x in r if x["success"]]
med = statistics.median
if not ok:
    print(f"{name:30s} solved  0/{len(r)}"); sys.exit()
ln = [x["length_xy"] for x in ok]
lb = [x["length_xy"] for x in ok if x["id"] in both]
tf = [x["time_first_solution"] for x in ok if x.get("time_first_solution") is not None]
print(f"{name:30s} solved {len(ok):2d}/{len(r)}  median length {med(ln):7.2f} m  "
      f"on the {len(both)} both solved {med(lb) if lb else float('nan'):7.2f} m  median t_first {med(tf):.4f} s")
PY
}
for m in park clutter maze; do
  if [ "$m" = park ]; then MAP="$ROOT/test-data/fcl/park.bt"; OMAP="$MAP"; else MAP="scene:$m:1"; OMAP="$WORK/$m.voxels.txt"; fi
  echo "== $m, $T s per pair"
  for c in reeds-shepp dubins straight; do
    "$LN" --quiet plan "$MAP" --pairs "$WORK/${m}_pairs.txt" --planner informed --car "$c" --time "$T" --bounds -20 20 -20 20 > "$WORK/ln_${c}_$m.jsonl"
  done
  "$WORK/ompl_bench" "$OMAP" "$WORK/${m}_pairs.txt" rrtstar-rs "$T" -20 20 -20 20 > "$WORK/ompl_rs_$m.jsonl" 2>/dev/null
  A="$WORK/ln_reeds-shepp_$m.jsonl"; B="$WORK/ompl_rs_$m.jsonl"
  for c in reeds-shepp dubins straight; do summ "lidarnav informed RRT* $c" "$WORK/ln_${c}_$m.jsonl" "$A" "$B"; done
  summ "OMPL 1.5 RRT* ReedsShepp" "$B" "$A" "$B"
done
