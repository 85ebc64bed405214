#!/usr/bin/env bash
# The onboard runtime never links the simulator: `lidarnav-autonomy` (what runs on the rover)
# must not depend on `lidarnav-sim`, the figure renderer `lidarnav-topview` or the
# experiments `lidarnav-experiment` through any normal, build or dev dependency (a
# dev-dependency would make "works without the simulator" untested). The experiments live in
# `lidarnav-experiment`, above the runtime. Fails, with the dependency path, when one appears.
set -euo pipefail
cd "$(dirname "$0")/.."

if ! tree=$(cargo tree -q -p lidarnav-autonomy -e normal,build,dev --prefix none); then
  echo "FAIL: cargo tree -p lidarnav-autonomy failed"
  exit 1
fi
status=0
for forbidden in lidarnav-sim lidarnav-topview lidarnav-experiment; do
  if grep -q "^$forbidden v" <<<"$tree"; then
    echo "FAIL: lidarnav-autonomy depends on $forbidden:"
    cargo tree -q -p lidarnav-autonomy -e normal,build,dev -i "$forbidden" || true
    status=1
  fi
done
if [ "$status" = 0 ]; then
  echo "ok: lidarnav-autonomy links none of lidarnav-sim, lidarnav-topview, lidarnav-experiment ($(grep -c . <<<"$tree") packages in its tree)"
fi
exit "$status"
