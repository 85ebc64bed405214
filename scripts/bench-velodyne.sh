#!/usr/bin/env bash
# Side-by-side decode speed on the real MRPT VLP-16 capture (293 data packets, 73 486 points),
# one core each: velodyne-decoder 3.1.0 (PyPI, C++ core; all packets in one ScanDecoder call)
# and lidarnav-velodyne (examples/velodyne_decode_bench.rs, release build). Both decode the
# same in-memory payloads REPEAT times and report points per second.
#   bash scripts/bench-velodyne.sh [REPEAT]
set -euo pipefail
cd "$(dirname "$0")/.."
REPEAT=${1:-50}
PY=${PYTHON:-python3}
export CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-target}
W=$(mktemp -d); trap 'rm -rf "$W"' EXIT
gunzip -c test-data/velodyne/sample_velodyne_vlp16_gps.pcap.gz > "$W/mrpt.pcap"
cargo build --quiet --release -p lidarnav-velodyne --example velodyne_decode_bench
OURS=$(taskset -c 0 "$CARGO_TARGET_DIR/release/examples/velodyne_decode_bench" "$W/mrpt.pcap" "$REPEAT" 2>/dev/null \
       || "$CARGO_TARGET_DIR/release/examples/velodyne_decode_bench" "$W/mrpt.pcap" "$REPEAT")
echo "$OURS"
if ! "$PY" -c 'import velodyne_decoder' 2>/dev/null; then
  "$PY" -m pip install --quiet 'velodyne-decoder==3.1.0' >/dev/null 2>&1 || true
fi
if ! "$PY" -c 'import velodyne_decoder' 2>/dev/null; then
  echo "velodyne-decoder not installable: only our figure above"; exit 0
fi
cat > "$W/vd_bench.py" <<'PY'
import sys, time, json
import velodyne_decoder as vd
path, repeat = sys.argv[1], int(sys.argv[2])
pk = [vd.VelodynePacket(ts, bytes(d)) for ts, d in vd.util.iter_pcap(path) if len(d) == vd.PACKET_SIZE]
cfg = vd.Config(model=vd.Model.VLP16, min_range=0.1, max_range=200.0)
dec = vd.ScanDecoder(cfg)
vec = vd.PacketVector(pk)
dec.decode(vec, False)
n = 0
t = time.perf_counter()
for _ in range(repeat):
    _, p = dec.decode(vec, False)
    n += len(p)
s = time.perf_counter() - t
print(json.dumps(dict(decoder='velodyne-decoder 3.1.0', packets=len(pk), repeat=repeat, points=n,
                      seconds=round(s, 6), points_per_s=round(n / s))))
PY
THEIRS=$(taskset -c 0 "$PY" "$W/vd_bench.py" "$W/mrpt.pcap" "$REPEAT" 2>/dev/null \
         || "$PY" "$W/vd_bench.py" "$W/mrpt.pcap" "$REPEAT")
echo "$THEIRS"
"$PY" - "$OURS" "$THEIRS" <<'PY'
import sys, json
a, b = json.loads(sys.argv[1]), json.loads(sys.argv[2])
print(f"lidarnav {a['points_per_s']/1e6:.1f} M points/s, velodyne-decoder {b['points_per_s']/1e6:.1f} M points/s: ratio {a['points_per_s']/b['points_per_s']:.2f}x")
PY
