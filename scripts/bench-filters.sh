#!/usr/bin/env bash
# Side-by-side benchmarks of lidarnav-filters and PCL 1.13 on the same clouds in one run, the
# ground-segmentation scores of the local model, single-plane RANSAC and Patchwork++
# (pypatchworkpp) on the same labelled scenes, and the criterion benches of the chain.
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
python3 -c "import pypatchworkpp" 2>/dev/null || pip install -q pypatchworkpp numpy
g++ -O2 -std=c++17 scripts/pcl_filters_bench.cpp -o "$W/pcl_filters_bench" \
  $(pkg-config --cflags --libs pcl_io pcl_filters pcl_segmentation pcl_sample_consensus)
cargo build -q --release -p lidarnav-filters --example bench_cases --example ground_scenes
"$T/release/examples/ground_scenes" --out "$W/scenes" --json > "$W/ours_ground.json"
for cloud in test-data/pcl/room_scan.pcd "$W/scenes/rough_s1.pcd"; do
  echo "== $cloud ($REPS repetitions, median ms)"
  { "$W/pcl_filters_bench" "$cloud" "$REPS"; "$T/release/examples/bench_cases" "$cloud" "$REPS"; } > "$W/times.jsonl"
  python3 - "$W/times.jsonl" <<'PY'
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
pcl = {r["case"]: r for r in rows if r["lib"] == "pcl"}
print(f'{"case":<22} {"PCL ms":>9} {"ours ms":>9} {"speed-up":>9}  outputs (PCL / ours)')
for r in rows:
    if r["lib"] != "lidarnav":
        continue
    p = pcl.get(r["case"].replace("_1thread", ""))
    if p:
        print(f'{r["case"]:<22} {p["ms_median"]:>9.2f} {r["ms_median"]:>9.2f} {p["ms_median"]/r["ms_median"]:>8.1f}x  {p["out"]} / {r["out"]}')
PY
done
echo "== ground segmentation on labelled synthetic VLP-16 scenes"
python3 scripts/patchwork_score.py "$W/scenes" > "$W/pw.jsonl"
python3 - "$W/ours_ground.json" "$W/pw.jsonl" <<'PY'
import json, sys
rows = json.load(open(sys.argv[1])) + [json.loads(l) for l in open(sys.argv[2]) if l.startswith("{")]
rows.sort(key=lambda r: (r["scene"], r["method"]))
print(f'{"scene":<12} {"method":<12} {"obst.recall":>11} {"gnd.prec":>9} {"gnd.recall":>10} {"obstacles kept":>15} {"ms":>7}')
for r in rows:
    print(f'{r["scene"]:<12} {r["method"]:<12} {100*r["obstacle_recall"]:>10.1f}% {100*r["ground_precision"]:>8.1f}% {100*r["ground_recall"]:>9.1f}% {r["obstacles_kept"]:>6}/{r["obstacles_seen"]:<3} {100*r["obstacles_kept_share"]:>4.0f}% {r["ms"]:>7.1f}')
by = {}
for r in rows:
    a = by.setdefault(r["method"], [0, 0, 0, 0])
    a[0] += r["obstacles_kept"]; a[1] += r["obstacles_seen"]; a[2] += r["ground_precision"]; a[3] += 1
for m, (k, s, p, n) in sorted(by.items()):
    print(f'ALL {m:<12} obstacles kept {k}/{s} = {100*k/s:.1f}%   mean ground precision {100*p/n:.1f}%')
PY
echo "== criterion: chain on one VLP-16 revolution, one core"
RAYON_NUM_THREADS=1 cargo bench -q -p lidarnav-filters --bench filters -- --warm-up-time 1 --measurement-time 3 2>&1 | grep -E "time:|^[a-z_/0-9]+ " || true
