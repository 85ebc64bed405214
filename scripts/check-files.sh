#!/usr/bin/env bash
# Cross-checks lidarnav's file writers against independent readers:
#   - LAS / LAZ written by lidarnav-cloudio, read by laspy (+ lazrs): count, bounds, GPS times,
#     the "ring" extra-bytes dimension, the WKT CRS VLR;
#   - binary PCD read by scripts/pcd_reference.py (numpy); PLY by a numpy structured read;
#   - an MCAP recording written by lidarnav-record, read by the official Python mcap reader.
# SKIPs (exit 0) when the Python peers cannot be installed; exits non-zero only on a mismatch.
set -uo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-target}"

if ! python3 -c 'import laspy, lazrs, mcap, zstandard, lz4, numpy' 2>/dev/null; then
  pip install --quiet 'laspy[lazrs]' mcap zstandard lz4 numpy python-lzf >/dev/null 2>&1 ||
    { echo "SKIP: pip could not install laspy[lazrs] / mcap"; exit 0; }
fi
python3 -c 'import laspy, lazrs, mcap, zstandard, lz4, numpy' 2>/dev/null ||
  { echo "SKIP: laspy[lazrs] / mcap not importable after pip install"; exit 0; }

tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

cargo run --quiet -p lidarnav-cloudio --example write_cloud_sample -- "$tmp" >"$tmp/cloud.json" || exit 1
cargo run --quiet -p lidarnav-record --example write_mcap_sample -- "$tmp/sample.mcap" >"$tmp/mcap.json" || exit 1

python3 - "$tmp" <<'PY'
import json, sys
import laspy, numpy as np
from mcap.reader import make_reader

d = sys.argv[1]
exp = json.load(open(f"{d}/cloud.json"))
bad = []
def check(what, ok, detail=""):
    print(("ok   " if ok else "FAIL ") + what + (f" ({detail})" if detail else ""))
    if not ok:
        bad.append(what)

for ext in ("las", "laz"):
    las = laspy.read(f"{d}/sample.{ext}")
    h = las.header
    check(f"{ext}: version 1.4, point format 6", (h.version.major, h.version.minor, h.point_format.id) == (1, 4, 6),
          f"{h.version} fmt {h.point_format.id}")
    check(f"{ext}: point count", h.point_count == exp["count"] == len(las.points), f"{h.point_count}")
    for k, ax in enumerate("xyz"):
        v = np.asarray(getattr(las, ax))
        check(f"{ext}: {ax} bounds", abs(v.min() - exp["min"][k]) < 1e-3 and abs(v.max() - exp["max"][k]) < 1e-3,
              f"{v.min()}..{v.max()}")
        check(f"{ext}: header {ax} bounds", abs(h.mins[k] - exp["min"][k]) < 1e-3 and abs(h.maxs[k] - exp["max"][k]) < 1e-3)
    t = np.asarray(las.gps_time)
    check(f"{ext}: GPS times", t[0] == exp["gps_time_first"] and t[-1] == exp["gps_time_last"], f"{t[0]} {t[-1]}")
    check(f"{ext}: ring extra-bytes dimension", "ring" in list(las.point_format.extra_dimension_names),
          str(list(las.point_format.extra_dimension_names)))
    if "ring" in list(las.point_format.extra_dimension_names):
        r = np.asarray(las["ring"])
        check(f"{ext}: ring values", r.max() == exp["ring_max"] and r.min() == 0 and r[17] == 1)
    wkt = [v for v in h.vlrs if v.record_id == 2112]
    text = (wkt[0].string if hasattr(wkt[0], "string") else bytes(wkt[0].record_data).decode()) if wkt else ""
    check(f"{ext}: WKT CRS VLR", len(wkt) == 1 and exp["wkt"] in text, text[:40])

# PCD through the independent reference reader
import subprocess
out = subprocess.run([sys.executable, "scripts/pcd_reference.py", f"{d}/sample.pcd"], capture_output=True, text=True)
lines = dict(l.split(" ", 1) for l in out.stdout.splitlines() if not l.startswith("#"))
check("pcd: point count (pcd_reference.py)", lines.get("points") == str(exp["count"]), lines.get("points", out.stderr[-200:]))
mn = [float(v) for v in lines.get("min", "0 0 0").split()]
check("pcd: bounds", all(abs(a - b) < 1e-5 for a, b in zip(mn, exp["min"])), str(mn))

# PLY: header + numpy structured read
raw = open(f"{d}/sample.ply", "rb").read()
end = raw.index(b"end_header\n") + len(b"end_header\n")
hdr = raw[:end].decode().split("\n")
n = int([l for l in hdr if l.startswith("element vertex")][0].split()[2])
tmap = {"float": "<f4", "uchar": "u1", "double": "<f8"}
props = [l.split() for l in hdr if l.startswith("property")]
arr = np.frombuffer(raw, dtype=np.dtype([(p[2], tmap[p[1]]) for p in props]), count=n, offset=end)
check("ply: vertex count", n == exp["count"] and len(raw) == end + n * arr.dtype.itemsize)
check("ply: x bounds", abs(arr["x"].min() - exp["min"][0]) < 1e-5 and abs(arr["x"].max() - exp["max"][0]) < 1e-5)

# MCAP through the official Python reader
mexp = json.load(open(f"{d}/mcap.json"))
with open(f"{d}/sample.mcap", "rb") as f:
    reader = make_reader(f)
    summary = reader.get_summary()
    msgs = list(reader.iter_messages())
topics = {}
for schema, channel, message in msgs:
    topics.setdefault(channel.topic, []).append(message)
raw_n = sum(len(v) for t, v in topics.items() if t in ("/vlp16/data", "/gnss/sbp", "/imu/mip"))
check("mcap: message count", len(msgs) == mexp["messages"], f"{len(msgs)}")
check("mcap: raw message count", raw_n == mexp["raw"], f"{raw_n}")
check("mcap: statistics", summary is not None and summary.statistics.message_count == mexp["messages"])
chans = {c.topic: c for c in summary.channels.values()}
check("mcap: raw channels schemaless octet-stream",
      all(chans[t].schema_id == 0 and chans[t].message_encoding == "application/octet-stream"
          for t in ("/vlp16/data", "/gnss/sbp", "/imu/mip")))
check("mcap: foxglove schemas", {summary.schemas[chans[t].schema_id].name for t in ("/pose", "/tf", "/cloud")}
      == {"foxglove.PoseInFrame", "foxglove.FrameTransform", "foxglove.PointCloud"})
times = [m.log_time for _, _, m in msgs]
check("mcap: log times", times[0] == mexp["first_log_time"] and times[-1] == mexp["last_log_time"]
      and all(m.log_time == m.publish_time for _, _, m in msgs))
check("mcap: chunks zstd", all(ci.compression == "zstd" for ci in summary.chunk_indexes) and len(summary.chunk_indexes) >= 1)
vlp = topics["/vlp16/data"]
check("mcap: payload bytes", bytes(vlp[3].data) == bytes((3 * 3 + k) % 251 for k in range(1206)))
cloud = json.loads(topics["/cloud"][0].data)
check("mcap: foxglove.PointCloud JSON", cloud["point_stride"] == 20 and cloud["fields"][0]["name"] == "x")

print(f"{len(bad)} failed" if bad else "all file cross-checks passed")
sys.exit(1 if bad else 0)
PY
