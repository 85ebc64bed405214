#!/usr/bin/env bash
# Cross-check of lidarnav-mip against MicroStrain's mip_sdk.
#
# mip_sdk is a C/C++ library (github LORD-MicroStrain/mip_sdk) with no package on the registries
# this project's machines reach (crates.io, PyPI, Debian, npm), so it cannot be installed here
# and this check skips. The comparison with mip_sdk still runs on every `cargo test`: the
# committed mip_sdk decode of a real 8 384-packet stream (test-data/mip/
# mip_data.mipsdk_decoded.jsonl.gz) is checked packet for packet and field for field, and
# mip_sdk's packet example bytes and checksums byte for byte
# (crates/mip/tests/real_data.rs).
#
# If a built mip_sdk is at hand, point MIP_SDK_DIR at it: this script then reports that it
# was found but still has no driver for it (none is kept in the repository yet).
set -euo pipefail
if [ -n "${MIP_SDK_DIR:-}" ] && [ -d "$MIP_SDK_DIR" ]; then
  echo "SKIP: mip_sdk found at $MIP_SDK_DIR, but no driver program for it is kept in the repository yet"
  exit 0
fi
if python3 -c 'import mip_sdk' 2>/dev/null || pkg-config --exists mip 2>/dev/null; then
  echo "SKIP: an installed mip_sdk was found, but no driver program for it is kept in the repository yet"
  exit 0
fi
echo "SKIP: mip_sdk (C/C++) is not installable from the reachable package registries; the committed mip_sdk decode is checked by 'cargo test -p lidarnav-mip --test real_data'"
exit 0
