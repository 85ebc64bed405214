#!/usr/bin/env bash
# Cross-checks lidarnav-sbp against Swift's Python `sbp` 6.5.2 package on inputs the committed
# tests do not cover: the two real logs damaged on purpose (bit flips, false preambles with long
# lengths, garbage runs, a cut-off end), decoded by both with byte-wise resync; the frame
# lists (offset, type, sender, length, CRC) and the fields of every interpreted message must
# agree. Prints "SKIP: <why>" and exits 0 when the peer cannot be installed.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-target}"

if ! python3 -c 'import sbp, sys; sys.exit(0 if sbp.__version__.startswith("6.5.2") else 1)' 2>/dev/null; then
  pip install -q sbp==6.5.2 >/dev/null 2>&1 || true
fi
if ! python3 -c 'import sbp.table' 2>/dev/null; then
  echo "SKIP: the Python sbp 6.5.2 package cannot be installed here (pip install sbp==6.5.2 failed)"
  exit 0
fi

# Dev profile: reuses what `cargo test --workspace` already built in CI.
cargo build -q -p lidarnav-sbp --example sbp_decode
bin="$CARGO_TARGET_DIR/debug/examples/sbp_decode"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

status=0
for name in roundtrip piksi_v2_20150423-154336; do
  python3 - "test-data/sbp/$name.sbp" "$work/$name.bad.sbp" <<'PY'
import random, sys
data = bytearray(open(sys.argv[1], 'rb').read())
rng = random.Random(20261214)
for _ in range(len(data) // 500):            # bit flips
    i = rng.randrange(len(data)); data[i] ^= 1 << rng.randrange(8)
out = bytearray(); i = 0
while i < len(data):                          # false preambles and garbage between chunks
    n = rng.randrange(50, 3000); out += data[i:i + n]; i += n
    r = rng.random()
    if r < 0.3:
        out += bytes([0x55, rng.randrange(256), rng.randrange(256), rng.randrange(256), rng.randrange(256), 255])
    elif r < 0.5:
        out += bytes(rng.randrange(256) for _ in range(rng.randrange(1, 40)))
out = out[:len(out) - 37]                     # cut off mid-frame
open(sys.argv[2], 'wb').write(out)
PY
  python3 -W ignore test-data/sbp/sbp_ref.py "$work/$name.bad.sbp" "$work/$name.ref.jsonl.gz" >/dev/null
  "$bin" "$work/$name.bad.sbp" > "$work/$name.ours.jsonl" 2> "$work/$name.skips.txt"
  python3 - "$work/$name.ref.jsonl.gz" "$work/$name.ours.jsonl" "$name" <<'PY' || status=1
import gzip, json, sys
ref = [json.loads(l) for l in gzip.open(sys.argv[1], 'rt')]
ours = [json.loads(l) for l in open(sys.argv[2])]
# lidarnav-sbp refuses frames of message type 0 (55 00 00 00 00 00 00 00 has a "good" CRC):
null = [r for r in ref if r['msg_type'] == 0]
ref = [r for r in ref if r['msg_type'] != 0]
KEYS = {'MsgPosLLH': ['tow', 'lat', 'lon', 'height', 'h_accuracy', 'v_accuracy', 'n_sats', 'flags'],
        'MsgPosLLHDepA': ['tow', 'lat', 'lon', 'height', 'h_accuracy', 'v_accuracy', 'n_sats', 'flags'],
        'MsgBaselineNED': ['tow', 'n', 'e', 'd', 'h_accuracy', 'v_accuracy', 'n_sats', 'flags'],
        'MsgBaselineNEDDepA': ['tow', 'n', 'e', 'd', 'h_accuracy', 'v_accuracy', 'n_sats', 'flags'],
        'MsgGPSTime': ['wn', 'tow', 'ns_residual', 'flags'],
        'MsgGPSTimeDepA': ['wn', 'tow', 'ns_residual', 'flags'],
        'MsgUtcTime': ['flags', 'tow', 'year', 'month', 'day', 'hours', 'minutes', 'seconds', 'ns']}
bad = []
if len(ref) != len(ours):
    bad.append(f'frame count: sbp {len(ref)}, lidarnav {len(ours)}')
fields_checked = 0
for r, o in zip(ref, ours):
    for k in ('offset', 'msg_type', 'sender', 'crc'):
        if r[k] != o[k]:
            bad.append(f"frame {r['i']} {k}: sbp {r[k]}, lidarnav {o[k]}")
    name = r['name']
    if name in KEYS:
        if o['name'] != name:
            bad.append(f"frame {r['i']}: sbp {name}, lidarnav {o['name'] or 'not interpreted'}")
            continue
        for k in KEYS[name]:
            if r['fields'][k] != o['fields'][k]:
                bad.append(f"frame {r['i']} {name}.{k}: sbp {r['fields'][k]}, lidarnav {o['fields'][k]}")
        fields_checked += 1
    elif o['name']:
        bad.append(f"frame {r['i']}: lidarnav interprets {o['name']}, sbp says {name}")
    if len(bad) > 20:
        break
if bad:
    print(f'MISMATCH {sys.argv[3]}:'); print('\n'.join(bad[:20])); sys.exit(1)
print(f'ok {sys.argv[3]} (damaged): {len(ours)} frames agree, {fields_checked} interpreted messages '
      f'field for field; {len(null)} type-0 null frames refused by lidarnav only')
PY
  echo "   lidarnav skips: $(cat "$work/$name.skips.txt")"
done
exit $status
