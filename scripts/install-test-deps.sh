#!/usr/bin/env bash
# Installs the optional peers the cross-check scripts use. Every install may fail on a machine
# without network; the checks then skip and say so.
set -u
# velodyne: velodyne-decoder for scripts/check-velodyne.sh and scripts/bench-velodyne.sh
python3 -m pip install --quiet "velodyne-decoder==3.1.0" || echo "velodyne-decoder not installed: check-velodyne.sh will skip"
# mip, sbp: Swift's Python sbp package for scripts/check-sbp.sh and scripts/bench-serial.sh
# (mip_sdk, the MIP peer, is C/C++ and on no reachable registry: check-mip.sh skips)
python3 -m pip install --quiet "sbp==6.5.2" || echo "sbp not installed: check-sbp.sh will skip"
# record, cloudio: laspy+lazrs, the Python mcap reader, numpy/python-lzf for scripts/check-files.sh
python3 -m pip install --quiet "laspy[lazrs]==2.7.0" "mcap==1.6.0" zstandard lz4 numpy python-lzf || echo "laspy/mcap not installed: check-files.sh will skip"
# collision: FCL 0.7.0 (and liboctomap) for scripts/check-collision.sh; planning benches also use libompl-dev
(apt-get install -y libfcl-dev liboctomap-dev libeigen3-dev g++ >/dev/null 2>&1 || { apt-get update >/dev/null 2>&1 && apt-get install -y libfcl-dev liboctomap-dev libeigen3-dev g++ >/dev/null 2>&1; }) || echo "libfcl-dev not installed: check-collision.sh will skip"
# autopilot: pymavlink (MAVProxy's library) as the ground station of scripts/check-autopilot.sh
python3 -m pip install --quiet "pymavlink==2.4.50" || echo "pymavlink not installed: check-autopilot.sh will skip"
# gcs: headless Chromium (Debian's package) and Playwright for Python, driving the system browser
# (never `playwright install`), for scripts/check-gcs.sh
(apt-get install -y chromium >/dev/null 2>&1 || { apt-get update >/dev/null 2>&1 && apt-get install -y chromium >/dev/null 2>&1; }) || echo "chromium not installed: check-gcs.sh will skip"
python3 -m pip install --quiet "playwright==1.66.1" || echo "playwright not installed: check-gcs.sh will skip"
# gcs (Foxglove stream): Foxglove's own client library and `ws` from npm, for scripts/check-foxglove.sh
(command -v npm >/dev/null 2>&1 && mkdir -p "${TMPDIR:-/tmp}/lidarnav-foxglove-peer" && cd "${TMPDIR:-/tmp}/lidarnav-foxglove-peer" && npm install --silent --no-audit --no-fund --no-save "@foxglove/ws-protocol@0.8.0" "ws@8.23.0" >/dev/null 2>&1) || echo "@foxglove/ws-protocol not installed: check-foxglove.sh will skip"
