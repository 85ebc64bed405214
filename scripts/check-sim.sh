#!/usr/bin/env bash
# Cross-checks the simulator's wire bytes with independent decoders: velodyne-decoder 3.1.0
# (VLP-16 pcap) and the `sbp` 6.5.2 Python package (SBP serial bytes). SKIPs when they cannot
# be installed. Exits non-zero only on a real mismatch.
set -u
cd "$(dirname "$0")/.."
if ! python3 -c 'import velodyne_decoder, sbp, numpy' 2>/dev/null; then
  python3 -m pip install -q 'velodyne-decoder==3.1.0' 'sbp==6.5.2' numpy >/dev/null 2>&1 || true
fi
if ! python3 -c 'import velodyne_decoder, sbp, numpy' 2>/dev/null; then
  echo "SKIP: velodyne-decoder / sbp / numpy not installable (no network?)"; exit 0
fi
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$PWD/target}"
cargo build -q -p lidarnav || { echo "build failed"; exit 1; }
bin="$CARGO_TARGET_DIR/debug/lidarnav"
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
"$bin" simulate benches --duration 3 --seed 3 -o "$tmp/sim.mcap" --pcap "$tmp/sim.pcap" \
  --sbp-out "$tmp/sim.sbp" --points-csv "$tmp/points.csv" --json > "$tmp/summary.json" || exit 1
python3 scripts/check_sim.py "$tmp/sim.pcap" "$tmp/points.csv" "$tmp/sim.sbp" "$tmp/summary.json"
