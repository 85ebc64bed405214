#!/usr/bin/env bash
# Installs the optional peers the cross-check scripts use. Every install may fail on a machine
# without network; the checks then skip and say so.
set -u
echo "no extra test dependencies yet"
