#!/usr/bin/env bash
# Cross-check of lidarnav-velodyne against velodyne-decoder 3.1.0 (PyPI), decoding live:
#  1. the real captures in test-data/velodyne (MRPT strongest-return, nebula dual-return):
#     every data packet on its own, point by point (count, ring, return type, intensity,
#     firing time, xyz within 5 mm, azimuth within 0.12°);
#  2. a synthetic capture written by our encoders (wrap, dual return, position packets, and a
#     field-of-view gap): outside the gap packets both must agree as above; in the gap packets
#     we must follow the documented rule (measured rate), and the script prints how far
#     velodyne-decoder's one-rate-per-packet interpolation is off there.
# Prints "SKIP: <why>" and exits 0 when velodyne-decoder cannot be installed.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if ! command -v "$PY" >/dev/null; then echo "SKIP: no python3"; exit 0; fi
if ! "$PY" -c 'import velodyne_decoder' 2>/dev/null; then
  "$PY" -m pip install --quiet 'velodyne-decoder==3.1.0' >/dev/null 2>&1 || true
fi
if ! "$PY" -c 'import velodyne_decoder, numpy' 2>/dev/null; then
  echo "SKIP: velodyne-decoder (PyPI) is not installable here"; exit 0
fi
export CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-target}
# dev profile: `cargo test --workspace` built this example already (no release build in CI)
cargo build --quiet -p lidarnav-velodyne --example velodyne_tool
TOOL="$CARGO_TARGET_DIR/debug/examples/velodyne_tool"
W=$(mktemp -d); trap 'rm -rf "$W"' EXIT
gunzip -c test-data/velodyne/sample_velodyne_vlp16_gps.pcap.gz > "$W/mrpt.pcap"
gunzip -c test-data/velodyne/nebula_vlp16_dual.pcap.gz > "$W/nebula.pcap"
"$TOOL" synth "$W/synth.pcap"
for p in mrpt nebula synth; do "$TOOL" dump "$W/$p.pcap" > "$W/$p.ours.csv"; done
"$PY" - "$W" <<'PY'
import sys, csv, math, struct
import numpy as np
import velodyne_decoder as vd
W = sys.argv[1]
cfg = lambda: vd.Config(model=vd.Model.VLP16, min_range=0.1, max_range=200.0, min_angle=0.0,
                        max_angle=360.0, cut_angle=None, timestamp_first_packet=False)

def vd_packets(path):
    dec = vd.ScanDecoder(cfg())
    out = []
    for ts, d in vd.util.iter_pcap(path):
        d = bytes(d)
        if len(d) != vd.PACKET_SIZE:
            continue
        _, p = dec.decode(vd.PacketVector([vd.VelodynePacket(ts, d)]), False)
        out.append((d, np.asarray(p)))
    return out

def ours(path):
    rows = {}
    with open(path) as f:
        for r in csv.DictReader(f):
            rows.setdefault(int(r['pkt']), []).append(r)
    return rows

def adiff(a, b):
    d = (a - b) % 360.0
    return min(d, 360.0 - d)

def measured_rule(d):
    """Documented rule, from the raw bytes: mean of the plausible block steps."""
    dual = d[1204] == 0x39
    az = [struct.unpack_from('<H', d, b * 100 + 2)[0] for b in range(12)]
    cols = az[::2] if dual else az
    steps = [(cols[i + 1] - cols[i]) % 36000 for i in range(len(cols) - 1)]
    ok = [s for s in steps if s <= 100]
    return sum(ok) / len(ok) / 110.592, az, dual

fail = 0
for name in ['mrpt', 'nebula', 'synth']:
    ref = vd_packets(f'{W}/{name}.pcap')
    me = ours(f'{W}/{name}.ours.csv')
    n = 0; max_az = 0.0; max_xyz = 0.0; gap_vd_err = 0.0; gap_pkts = 0
    for i, (raw, p) in enumerate(ref):
        mine = me.get(i, [])
        if len(mine) != len(p):
            print(f'MISMATCH {name} packet {i}: {len(mine)} points vs velodyne-decoder {len(p)}'); fail += 1; continue
        rate, az, dual = measured_rule(raw)
        cols = az[::2] if dual else az
        gap = any((cols[k + 1] - cols[k]) % 36000 > 100 for k in range(len(cols) - 1))
        gap_pkts += gap
        for m, r in zip(mine, p):
            x, y, z = float(m['x']), float(m['y']), float(m['z'])
            same = (int(m['ring']) == int(r[6]) and int(m['return_type']) == int(r[7])
                    and int(m['intensity']) == int(r[3]) and abs(float(m['time']) - float(r[4])) < 1e-7)
            if not same:
                print(f'MISMATCH {name} packet {i}: {m} vs {list(r)}'); fail += 1; break
            my_az = float(m['azimuth'])
            vd_az = math.degrees(math.atan2(-r[1], r[0])) % 360.0
            if gap:
                # ours must follow the rule; velodyne-decoder's error is reported
                t_us = float(m['time']) * 1e6
                col = int(t_us / 110.592 + 1e-6)
                blk = 2 * col if dual else col
                expect = (az[blk] + rate * (t_us - 110.592 * col)) / 100.0 % 360.0
                if adiff(my_az, expect) > 0.01:
                    print(f'MISMATCH {name} packet {i}: azimuth {my_az} vs rule {expect}'); fail += 1; break
                if math.hypot(r[0], r[1]) > 0.3:
                    gap_vd_err = max(gap_vd_err, adiff(vd_az, expect))
                continue
            e = math.sqrt((x - r[0]) ** 2 + (y - r[1]) ** 2 + (z - r[2]) ** 2)
            max_xyz = max(max_xyz, e)
            if math.hypot(r[0], r[1]) > 0.3:
                max_az = max(max_az, adiff(my_az, vd_az))
            n += 1
    ok = max_az <= 0.12 and max_xyz <= 0.005
    fail += not ok
    msg = f'{name}: {len(ref)} data packets, {n} points compared: max azimuth diff {max_az:.4f} deg, max xyz diff {max_xyz*1e3:.2f} mm'
    if gap_pkts:
        msg += f'; {gap_pkts} packets with a field-of-view gap: velodyne-decoder is off the measured-rate rule by up to {gap_vd_err:.3f} deg there'
    print(('OK   ' if ok else 'FAIL ') + msg)
sys.exit(1 if fail else 0)
PY
