#!/usr/bin/env bash
# Side-by-side benchmarks of lidarnav-filters and PCL 1.13 on the same clouds in one run, the
# ground-segmentation scores of the local model, single-plane RANSAC and Patchwork++
# (pypatchworkpp) on the same labelled scenes (scripts/bench-ground.sh), and the criterion
# benches of the chain (default and autonomy-loop configurations), and the chains' CPU time per
# revolution (examples/chain_cpu.rs: the wall clock of a shared machine includes other processes).
# usage: scripts/bench-filters.sh [REPS]      (figures go into BENCHMARKS.md, "Filters")
set -eu
cd "$(dirname "$0")/.."
REPS=${1:-5}
T=${CARGO_TARGET_DIR:-target}
W=$(mktemp -d)
trap 'rm -rf "$W"' EXIT
if ! pkg-config --exists pcl_filters 2>/dev/null; then
  apt-get install -y -qq libpcl-dev g++ pkg-config >/dev/null 2>&1 \
    || { apt-get update -qq && apt-get install -y -qq libpcl-dev g++ pkg-config; }
fi
g++ -O2 -std=c++17 scripts/pcl_filters_bench.cpp -o "$W/pcl_filters_bench" \
  $(pkg-config --cflags --libs pcl_io pcl_filters pcl_segmentation pcl_sample_consensus)
cargo build -q --release -p lidarnav-filters --example bench_cases --example ground_scenes --example chain_cpu
"$T/release/examples/ground_scenes" --out "$W/scenes" > /dev/null
# PCL and lidarnav alternate ROUNDS times per cloud (the machine is shared: a load burst hits
# both); each case reports the lowest of its per-round medians.
ROUNDS=${ROUNDS:-3}
for cloud in test-data/pcl/room_scan.pcd "$W/scenes/rough_s1.pcd" "$W/scenes/sim_rough_s1.pcd"; do
  echo "== $cloud ($ROUNDS interleaved rounds of $REPS repetitions; best round's median ms)"
  : > "$W/times.jsonl"
  for _ in $(seq "$ROUNDS"); do
    "$W/pcl_filters_bench" "$cloud" "$REPS" >> "$W/times.jsonl"
    RAYON_NUM_THREADS=1 "$T/release/examples/bench_cases" "$cloud" "$REPS" >> "$W/times.jsonl"
    # SOR with its default parallel search on both cores (PCL's filter is single-threaded)
    RAYON_NUM_THREADS=2 "$T/release/examples/bench_cases" "$cloud" "$REPS" sor_k50_s0.55_2 >> "$W/times.jsonl"
  done
  python3 - "$W/times.jsonl" <<'PY'
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
best = {}
for r in rows:
    k = (r["lib"], r["case"])
    if k not in best or r["ms_median"] < best[k]["ms_median"]:
        best[k] = r
print(f'{"case":<22} {"PCL ms":>9} {"ours ms":>9} {"speed-up":>9}  outputs (PCL / ours)')
for (lib, case), r in best.items():
    if lib != "lidarnav":
        continue
    p = best.get(("pcl", case.replace("_1thread", "").replace("_2threads", "")))
    if p:
        print(f'{case:<22} {p["ms_median"]:>9.2f} {r["ms_median"]:>9.2f} {p["ms_median"]/r["ms_median"]:>8.1f}x  {p["out"]} / {r["out"]}')
PY
done
echo "== ground segmentation on labelled scenes (scripts/bench-ground.sh)"
scripts/bench-ground.sh
echo "== criterion: chain on one VLP-16 revolution, one core"
RAYON_NUM_THREADS=1 cargo bench -q -p lidarnav-filters --bench filters -- --warm-up-time 1 --measurement-time 3 2>&1 | grep -E "time:|^[a-z_/0-9]+ " || true
echo "== chains on the same revolution, wall clock and the thread's CPU time (what one core spends)"
"$T/release/examples/chain_cpu" 4
