#!/usr/bin/env bash
# Installs the optional peers the cross-check scripts use. Every install may fail on a machine
# without network; the checks then skip and say so.
set -u
echo "no extra test dependencies yet"
# velodyne: velodyne-decoder for scripts/check-velodyne.sh and scripts/bench-velodyne.sh
python3 -m pip install --quiet "velodyne-decoder==3.1.0" || echo "velodyne-decoder not installed: check-velodyne.sh will skip"
