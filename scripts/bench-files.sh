#!/usr/bin/env bash
# Side by side, same input, one run: lidarnav-record vs the Python mcap package (write + read of
# raw 1206-byte messages, zstd chunks), and lidarnav-cloudio vs laspy[lazrs] (write 1 M points as
# LAS and LAZ). Prints seconds and MB/s / Mpoints/s. SKIPs when the Python peers are missing.
set -uo pipefail
cd "$(dirname "$0")/.."
N_MSG=${N_MSG:-20000}
N_PTS=${N_PTS:-1000000}
python3 -c 'import laspy, lazrs, mcap, zstandard, numpy' 2>/dev/null ||
  pip install --quiet 'laspy[lazrs]' mcap zstandard numpy >/dev/null 2>&1 ||
  { echo "SKIP: pip could not install laspy[lazrs] / mcap"; exit 0; }
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
cargo build --quiet --release -p lidarnav-record -p lidarnav-cloudio --examples || exit 1
ours_mcap=$(cargo run --quiet --release -p lidarnav-record --example time_mcap -- "$tmp/ours.mcap" "$N_MSG") || exit 1
ours_cloud=$(cargo run --quiet --release -p lidarnav-cloudio --example time_write -- "$tmp" "$N_PTS") || exit 1
python3 - "$tmp" "$N_MSG" "$N_PTS" "$ours_mcap" "$ours_cloud" <<'PY'
import sys, time
import numpy as np, laspy
from mcap.writer import Writer, CompressionType
from mcap.reader import make_reader
d, n, npts = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
ours = dict(l.split() for l in (sys.argv[4] + "\n" + sys.argv[5]).splitlines())
payloads = [bytes((i * 7 + k * 13 + k // 100) % 256 for k in range(1206)) for i in range(n)]
t = time.perf_counter()
with open(f"{d}/py.mcap", "wb") as f:
    w = Writer(f, compression=CompressionType.ZSTD)
    w.start()
    c = w.register_channel("/vlp16/data", "application/octet-stream", 0)
    for i, p in enumerate(payloads):
        w.add_message(c, log_time=1_700_000_000_000_000_000 + i * 1_327_000, data=p, publish_time=0)
    w.finish()
pw = time.perf_counter() - t
t = time.perf_counter()
with open(f"{d}/py.mcap", "rb") as f:
    nb = sum(len(m.data) for _, _, m in make_reader(f).iter_messages())
pr = time.perf_counter() - t
assert nb == n * 1206
mb = n * 1206 / 1e6
print(f"MCAP, {n} raw messages of 1206 B ({mb:.1f} MB), zstd chunks:")
print(f"  write: lidarnav-record {float(ours['write']):.3f} s ({mb/float(ours['write']):.0f} MB/s)   python mcap {pw:.3f} s ({mb/pw:.0f} MB/s)")
print(f"  read:  lidarnav-record {float(ours['read']):.3f} s ({mb/float(ours['read']):.0f} MB/s)   python mcap {pr:.3f} s ({mb/pr:.0f} MB/s)")
i = np.arange(npts)
for ext in ("las", "laz"):
    t = time.perf_counter()
    h = laspy.LasHeader(point_format=6, version="1.4")
    h.add_extra_dim(laspy.ExtraBytesParams(name="ring", type=np.uint8))
    h.scales = [0.001] * 3
    h.offsets = [0, 0, 0]
    las = laspy.LasData(h)
    las.x = (i % 1000) * np.float32(0.01)
    las.y = (i // 1000) * np.float32(0.01)
    las.z = (i % 16) * np.float32(0.1)
    las.intensity = (i % 256) * 256
    las.gps_time = 1.5e8 + i * 1e-6
    las.ring = (i % 16).astype(np.uint8)
    las.write(f"{d}/py.{ext}")
    dt = time.perf_counter() - t
    o = float(ours[ext])
    print(f"{ext.upper()} write of {npts} points: lidarnav-cloudio {o:.3f} s ({npts/o/1e6:.2f} Mpts/s)   laspy {dt:.3f} s ({npts/dt/1e6:.2f} Mpts/s)")
print(f"PCD binary write of {npts} points: lidarnav-cloudio {float(ours['pcd']):.3f} s")
PY
