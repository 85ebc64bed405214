#!/usr/bin/env bash
# Side-by-side: lidarnav plan (RRT*, informed RRT*) vs OMPL 1.5 (Debian libompl-dev, harness
# scripts/ompl_bench.cpp with FCL box-vs-OcTree validity) at 0.5 s on three maps, same pairs:
#  - park: test-data/fcl/park.bt with the 20 OMPL reference pairs (reference = Lcirc_region);
#  - clutter: `scene:clutter:1` (350 random boxes on 40 x 40 m);
#  - maze: `scene:maze:1` (10 x 10 cells of 4 m, 0.2 m walls, 12 extra openings);
#  for clutter and maze, 20 pairs (free, >= 15 m apart) with Lazy Theta* reference lengths come
#  from `lidarnav plan --make-pairs`, and the voxels go to the OMPL harness as a voxel list.
# Prints solved pairs, median and worst length / reference, median time to first solution.
# Usage: scripts/bench-planning.sh [TIME]   (LIDARNAV_BIN=... to use a prebuilt binary)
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
name, path = sys.argv[1], sys.argv[2]
r = [json.loads(l) for l in open(path)]
ok = [x for x in r if x["success"]]
rat = sorted(x["ratio"] for x in ok if x.get("ratio") is not None)
tf = [x["time_first_solution"] for x in ok if x.get("time_first_solution") is not None]
it = [x["iterations"] for x in ok]
med = statistics.median
print(f"{name:28s} solved {len(ok):2d}/{len(r)}  median ratio {med(rat):.3f}  worst {max(rat):.3f}  "
      f"median t_first {med(tf):.4f} s  median iterations {med(it):.0f}" if ok else f"{name:28s} solved 0/{len(r)}")
PY
}
for m in park clutter maze; do
  if [ "$m" = park ]; then MAP="$ROOT/test-data/fcl/park.bt"; OMAP="$MAP"; else MAP="scene:$m:1"; OMAP="$WORK/$m.voxels.txt"; fi
  echo "== $m, $T s per pair"
  for p in rrtstar informed; do
    "$LN" --quiet plan "$MAP" --pairs "$WORK/${m}_pairs.txt" --planner "$p" --time "$T" --bounds -20 20 -20 20 > "$WORK/ln_${p}_$m.jsonl"
    summ "lidarnav $p" "$WORK/ln_${p}_$m.jsonl"
  done
  # OMPL's InformedRRTstar does not finish with the disk goal in this harness (it needs a
  # sampleable goal it can bound); its RRT* is the comparison the task asks for
  "$WORK/ompl_bench" "$OMAP" "$WORK/${m}_pairs.txt" rrtstar "$T" -20 20 -20 20 > "$WORK/ompl_rrtstar_$m.jsonl" 2>/dev/null
  summ "OMPL 1.5 rrtstar" "$WORK/ompl_rrtstar_$m.jsonl"
done
