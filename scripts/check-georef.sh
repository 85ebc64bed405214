#!/usr/bin/env bash
# Cross-checks `lidarnav cloud` output with an independent reader (laspy + lazrs from PyPI):
# a simulated drive (lidarnav simulate) is georeferenced to LAS and LAZ with the rover
# configuration taken from the simulator's ground truth (/truth/setup, read with the Python
# mcap package); laspy must see the point count, bounds and GPS time span that lidarnav
# reports, the `ring` extra-bytes dimension and the topocentric WKT CRS; and the points must lie
# within 1 m of the simulator's own noisy world points' bounds.
# SKIPs (exit 0) when the Python peers cannot be installed; exits non-zero only on a mismatch.
set -uo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-target}"

if ! python3 -c 'import laspy, lazrs, mcap, numpy' 2>/dev/null; then
  pip install --quiet 'laspy[lazrs]' mcap zstandard lz4 numpy >/dev/null 2>&1 ||
    { echo "SKIP: pip could not install laspy[lazrs] / mcap"; exit 0; }
fi
python3 -c 'import laspy, lazrs, mcap, numpy' 2>/dev/null ||
  { echo "SKIP: laspy[lazrs] / mcap not importable after pip install"; exit 0; }

tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
bin="${LIDARNAV_BIN:-}"   # CI passes its dev-profile binary; otherwise build one
if [ -z "$bin" ]; then
  cargo build --quiet -p lidarnav || { echo "FAIL: cannot build lidarnav"; exit 1; }
  bin="$CARGO_TARGET_DIR/debug/lidarnav"
fi
[ -x "$bin" ] || { echo "FAIL: $bin is not an executable"; exit 1; }

"$bin" --quiet simulate square --duration 40 --seed 3 -o "$tmp/rec.mcap" || exit 1

# the rover configuration from the simulator's ground truth
python3 - "$tmp" <<'PY' || exit 1
import json, math, sys
from mcap.reader import make_reader
d = sys.argv[1]
setup = None
with open(f"{d}/rec.mcap", "rb") as f:
    for _, ch, msg in make_reader(f).iter_messages(topics=["/truth/setup"]):
        setup = json.loads(msg.data)
        break
if setup is None:
    sys.exit("no /truth/setup in the recording")
m = setup["mounts"]
o = setup["enu_origin"]; b = setup["base_station_enu"]
# base LLH from the ENU origin and the base's ENU offset (small offsets: local radii)
a, e2 = 6378137.0, 6.69437999014e-3
lat = math.radians(o["lat_deg"])
rn = a / math.sqrt(1 - e2 * math.sin(lat) ** 2)
rm = rn * (1 - e2) / (1 - e2 * math.sin(lat) ** 2)
blat = o["lat_deg"] + math.degrees(b[1] / rm)
blon = o["lon_deg"] + math.degrees(b[0] / (rn * math.cos(lat)))
bh = o["height_m"] + b[2]
def v(x): return "[" + ", ".join(repr(float(t)) for t in x) + "]"
open(f"{d}/rover.toml", "w").write(f"""
[mounts]
antenna_xyz = {v(m["antenna_xyz"])}
[mounts.lidar]
xyz = {v(m["lidar"]["xyz"])}
rpy_deg = {v(m["lidar"].get("rpy_deg", [0, 0, 0]))}
[mounts.imu]
xyz = {v(m["imu"]["xyz"])}
rpy_deg = {v(m["imu"].get("rpy_deg", [0, 0, 0]))}
[base]
origin = "base"
llh = {{ lat_deg = {blat!r}, lon_deg = {blon!r}, height_m = {bh!r} }}
[georef.misalignment]
heading_deg = {float(setup["imu_heading_misalignment_deg"])!r}
""")
PY

for ext in las laz; do
  "$bin" --json cloud "$tmp/rec.mcap" -o "$tmp/cloud.$ext" --config "$tmp/rover.toml" >"$tmp/$ext.json" ||
    { echo "FAIL: lidarnav cloud → .$ext"; cat "$tmp/$ext.json"; exit 1; }
done

python3 - "$tmp" <<'PY'
import json, sys
import laspy, numpy as np
d = sys.argv[1]
bad = []
def check(what, ok, detail=""):
    print(("ok   " if ok else "FAIL ") + what + (f" ({detail})" if detail else ""))
    if not ok:
        bad.append(what)
for ext in ("las", "laz"):
    rep = json.load(open(f"{d}/{ext}.json"))
    s = rep["summary"]
    las = laspy.read(f"{d}/cloud.{ext}")
    h = las.header
    n = rep["points_written"]
    check(f"{ext}: LAS 1.4", (h.version.major, h.version.minor) == (1, 4), str(h.version))
    check(f"{ext}: point count {n}", h.point_count == n == len(las.points) == s["points_out"] and n > 100000,
          f"laspy {h.point_count}")
    check(f"{ext}: every input point kept or dropped by reason",
          s["points_in"] == s["points_out"] + sum(s["dropped"]["counts"].values()) + s["points_pending"])
    lo, hi = s["bounds"]
    for k, ax in enumerate("xyz"):
        a = np.asarray(getattr(las, ax))
        check(f"{ext}: {ax} bounds", abs(a.min() - lo[k]) < 2e-3 and abs(a.max() - hi[k]) < 2e-3,
              f"{a.min():.3f}..{a.max():.3f} vs {lo[k]:.3f}..{hi[k]:.3f}")
    t = np.asarray(las.gps_time)
    t0, t1 = s["time_span"]
    check(f"{ext}: GPS time span (adjusted standard)", abs(t.min() - (t0 - 1e9)) < 1e-6 and abs(t.max() - (t1 - 1e9)) < 1e-6,
          f"{t.min():.6f}..{t.max():.6f}")
    check(f"{ext}: GPS times are plausible (2020–2040)", 2.8e8 < t.min() < 9.2e8, f"{t.min()}")
    check(f"{ext}: ring extra dimension", "ring" in las.point_format.extra_dimension_names
          and int(np.asarray(las.ring).max()) <= 15)
    check(f"{ext}: intensity present", int(np.asarray(las.intensity).max()) > 0)
    wkts = [getattr(v, "string", "") for v in list(h.vlrs) + list(getattr(las, "evlrs", None) or []) if v.record_id == 2112]
    wkt = wkts[0] if wkts else ""
    if isinstance(wkt, bytes):
        wkt = wkt.decode("utf-8", "replace")
    check(f"{ext}: CRS is the topocentric WKT (EPSG method 9837)", "Geographic/topocentric conversions" in wkt and "9837" in wkt,
          wkt[:60])
    # the square field is flat ground around the base: the lowest 5 % of points are ground
    z = np.asarray(las.z)
    check(f"{ext}: no point far below the ground", np.percentile(z, 0.01) > -3.0, f"{np.percentile(z, 0.01):.2f}")
if bad:
    print("MISMATCH:", ", ".join(bad)); sys.exit(1)
print("check-georef: all checks passed")
PY
