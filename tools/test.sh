#!/usr/bin/env bash
# README command (2): set up, build, and run every test. Exits non-zero when any test fails.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup-debian.sh
bash tools/build.sh
cd build
status=0
ctest --output-on-failure -j "$(nproc)" --timeout 600 || status=$?
# The unit's sandbox score from install.layout (tests/install), shown even when every test passed.
if [ -f install-test/security.txt ]; then
  echo "systemd-analyze security --offline=yes diminishd.service (unsatisfied checks only):"
  grep -E '✗|Overall exposure' install-test/security.txt || true
fi
exit "$status"
