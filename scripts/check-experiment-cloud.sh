#!/usr/bin/env bash
# Reads the experiment's default cloud (cloud.laz, and the thinned one) with laspy + lazrs:
# LAS 1.4 point format 6, the header's count and bounds equal to the points', the "ring"
# extra-bytes dimension, every point near the scenario's area, and at most one point per
# voxel in the thinned cloud. SKIPs (exit 0) when laspy[lazrs] cannot be installed.
set -uo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-target}"

if ! python3 -c 'import laspy, lazrs, numpy' 2>/dev/null; then
  pip install --quiet 'laspy[lazrs]' numpy >/dev/null 2>&1 ||
    { echo "SKIP: pip could not install laspy[lazrs]"; exit 0; }
fi
python3 -c 'import laspy, lazrs, numpy' 2>/dev/null ||
  { echo "SKIP: laspy[lazrs] not importable after pip install"; exit 0; }

tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
cargo build --quiet -p lidarnav || exit 1
bin="$CARGO_TARGET_DIR/debug/lidarnav"
"$bin" experiment on-the-fly crossing --max-time 8 --no-recording -o "$tmp/full" >/dev/null || exit 1
"$bin" experiment on-the-fly crossing --max-time 8 --no-recording --cloud-voxel 0.1 -o "$tmp/thin" >/dev/null || exit 1

python3 - "$tmp" <<'PY'
import sys
import laspy, numpy as np
d = sys.argv[1]
bad = []
def check(what, ok, detail=""):
    print(("ok   " if ok else "FAIL ") + what + (f" ({detail})" if detail else ""))
    if not ok:
        bad.append(what)
n = {}
for run in ("full", "thin"):
    las = laspy.read(f"{d}/{run}/cloud.laz")
    h = las.header
    n[run] = len(las.points)
    check(f"{run}: LAS 1.4 point format 6", (h.version.major, h.version.minor, h.point_format.id) == (1, 4, 6))
    check(f"{run}: header count = points", h.point_count == len(las.points) > 1000, f"{h.point_count}")
    xyz = np.vstack([np.asarray(las.x), np.asarray(las.y), np.asarray(las.z)])
    check(f"{run}: header bounds = points'", np.allclose(xyz.min(axis=1), h.mins, atol=1e-3) and
          np.allclose(xyz.max(axis=1), h.maxs, atol=1e-3))
    # the crossing world: 16 × 10 m, the LiDAR's 30 m crop around it
    check(f"{run}: points near the area", np.abs(xyz[0]).max() < 40 and np.abs(xyz[1]).max() < 40,
          f"{xyz.min(axis=1)} … {xyz.max(axis=1)}")
    check(f"{run}: ring dimension", "ring" in list(las.point_format.extra_dimension_names))
    if run == "thin":
        # one point per 0.1 m voxel; the file's 1 mm rounding may move a point that lay
        # within 1 mm of a voxel face into its neighbour, so judge the points 1 mm inside
        f = xyz / 0.1 - np.floor(xyz / 0.1)
        inner = np.all((f > 0.011) & (f < 0.989), axis=0)
        keys = np.floor(xyz[:, inner] / 0.1).astype(np.int64)
        check("thin: one point per 0.1 m voxel", len(np.unique(keys, axis=1).T) == inner.sum(),
              f"{inner.sum()} points judged")
check("thinning keeps fewer points", n["thin"] < n["full"], f"{n['thin']} of {n['full']}")
sys.exit(1 if bad else 0)
PY
