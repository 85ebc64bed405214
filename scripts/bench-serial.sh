#!/usr/bin/env bash
# Side-by-side throughput of the serial-sensor decoders on the same input, in one run.
#   SBP: lidarnav-sbp vs Swift's Python `sbp` 6.5.2 package, on the real Piksi Multi log
#        (test-data/sbp/roundtrip.sbp) repeated to ~0.8 MB. Python runs the byte-wise-resync
#        loop of test-data/sbp/sbp_ref.py (framing, CRC, dispatch to message objects: the same
#        work as lidarnav, without writing JSON). (The package's own sbp.client.Framer does not
#        return at the end of an in-memory stream, so it is not timed.)
#   MIP: lidarnav-mip alone on the real stream (test-data/mip/mip_data.bin) repeated to
#        ~3.7 MB: the peer, mip_sdk, is a C/C++ library with no package on the reachable
#        registries (see scripts/check-mip.sh).
# Every decoder is timed in-process, file already in memory, best of 5 (Python: best of 3).
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-target}"
SBP_REPS="${SBP_REPS:-4}"
MIP_REPS="${MIP_REPS:-10}"

python3 -c 'import sbp.table' 2>/dev/null || pip install -q sbp==6.5.2 >/dev/null 2>&1 || true
cargo build -q --release -p lidarnav-sbp --example sbp_decode
cargo build -q --release -p lidarnav-mip --example mip_decode
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
python3 - "$SBP_REPS" "$work/sbp.bin" "$MIP_REPS" "$work/mip.bin" <<'PY'
import sys
open(sys.argv[2], 'wb').write(open('test-data/sbp/roundtrip.sbp', 'rb').read() * int(sys.argv[1]))
open(sys.argv[4], 'wb').write(open('test-data/mip/mip_data.bin', 'rb').read() * int(sys.argv[3]))
PY
echo "machine: $(nproc) cores, $(uname -m); $(date -u +%FT%TZ)"
echo "--- SBP ($(stat -c %s "$work/sbp.bin") bytes)"
"$CARGO_TARGET_DIR/release/examples/sbp_decode" --bench "$work/sbp.bin" 1
if python3 -c 'import sbp.table' 2>/dev/null; then
  python3 -W ignore - "$work/sbp.bin" <<'PY'
import json, struct, sys, time
import sbp
from sbp.msg import SBP, crc16
from sbp.table import dispatch
buf = open(sys.argv[1], 'rb').read()

def resync_loop(buf):
    # the loop of test-data/sbp/sbp_ref.py, without writing JSON
    i = 0; n = len(buf); k = 0
    while i + 8 <= n:
        if buf[i] != 0x55:
            i += 1; continue
        t, s, l = struct.unpack_from('<HHB', buf, i + 1)
        end = i + 8 + l
        if end > n: break
        c = struct.unpack_from('<H', buf, i + 6 + l)[0]
        if crc16(buf[i + 1:i + 6 + l]) != c:
            i += 1; continue
        dispatch(SBP(t, s, l, buf[i + 6:i + 6 + l], c)); k += 1
        i = end
    return k

for name, fn in (('python sbp 6.5.2 (sbp_ref.py loop)', resync_loop),):
    best = float('inf')
    for _ in range(3):
        t = time.perf_counter(); k = fn(buf); best = min(best, time.perf_counter() - t)
    print(json.dumps({'decoder': name, 'bytes': len(buf), 'frames': k, 'seconds': best, 'mb_per_s': len(buf) / best / 1e6}))
PY
else
  echo "SKIP python sbp: pip install sbp==6.5.2 failed"
fi
echo "--- MIP ($(stat -c %s "$work/mip.bin") bytes)"
"$CARGO_TARGET_DIR/release/examples/mip_decode" --bench "$work/mip.bin" 1
echo "mip_sdk: not installable from the reachable registries (C/C++ library); no peer timing"
