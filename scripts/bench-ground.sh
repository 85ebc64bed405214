#!/usr/bin/env bash
# Ground segmentation scored on labelled scenes: the simulator's (lidarnav-sim, one VLP-16
# revolution each on rough ±10 cm flat / 5° / 10° terrain among boxes 10 cm – 2 m, labelled with
# the simulator's per-return object ids) and the crate's synthetic ones, for lidarnav's local
# model (defaults and the keep_low_obstacles profile), single-plane RANSAC and Patchwork++
# (pypatchworkpp from PyPI, installed with pip; skipped clearly when it cannot be installed).
# usage: scripts/bench-ground.sh            (figures go into BENCHMARKS.md, "Filters")
set -eu
cd "$(dirname "$0")/.."
T=${CARGO_TARGET_DIR:-target}
W=$(mktemp -d)
trap 'rm -rf "$W"' EXIT
cargo build -q --release -p lidarnav-filters --example ground_scenes
"$T/release/examples/ground_scenes" --out "$W/scenes" --json > "$W/ours_ground.json"
: > "$W/pw.jsonl"
if python3 -c "import pypatchworkpp, numpy" 2>/dev/null \
  || pip install -q pypatchworkpp numpy >/dev/null 2>&1 \
  || pip install -q --break-system-packages pypatchworkpp numpy >/dev/null 2>&1; then
  python3 scripts/patchwork_score.py "$W/scenes" > "$W/pw.jsonl"
else
  echo "SKIP: Patchwork++ (pip install pypatchworkpp failed); lidarnav and RANSAC only"
fi
python3 - "$W/ours_ground.json" "$W/pw.jsonl" <<'PY'
import json, sys
rows = json.load(open(sys.argv[1])) + [json.loads(l) for l in open(sys.argv[2]) if l.startswith("{")]
rows.sort(key=lambda r: (r["scene"], r["method"]))
print(f'{"scene":<16} {"method":<12} {"obst.recall":>11} {"gnd.prec":>9} {"gnd.recall":>10} {"obstacles kept":>15} {"ms":>7}')
for r in rows:
    print(f'{r["scene"]:<16} {r["method"]:<12} {100*r["obstacle_recall"]:>10.1f}% {100*r["ground_precision"]:>8.1f}% {100*r["ground_recall"]:>9.1f}% {r["obstacles_kept"]:>6}/{r["obstacles_seen"]:<3} {100*r["obstacles_kept_share"]:>4.0f}% {r["ms"]:>7.1f}')
for src, pick in (("simulator", lambda s: s.startswith("sim_")), ("synthetic", lambda s: not s.startswith("sim_"))):
    by = {}
    for r in rows:
        if not pick(r["scene"]):
            continue
        a = by.setdefault(r["method"], [0, 0, 0, 0, 1.0, 0, 0, 0])
        a[0] += r["obstacles_kept"]; a[1] += r["obstacles_seen"]; a[2] += r["ground_precision"]; a[3] += 1
        a[4] = min(a[4], r["ground_precision"]); a[5] += r["obstacle_recall"]; a[6] += r["ground_recall"]; a[7] += r["ms"]
    for m, (k, s, p, n, mn, orec, grec, ms) in sorted(by.items()):
        print(f'ALL {src:<9} {m:<12} obstacles kept {k}/{s} = {100*k/s:.1f}%  ground precision mean {100*p/n:.2f}% (min {100*mn:.1f}%)  obstacle recall {100*orec/n:.1f}%  ground recall {100*grec/n:.1f}%  {ms/n:.1f} ms/scene')
PY
