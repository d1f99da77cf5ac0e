#!/usr/bin/env bash
# README command (2): set up, build, and run every test. Exits non-zero when any test fails.
#   1. build/ (the README's build): every CTest label, the 5-minute soak included (soak_short runs
#      alone, RUN_SERIAL; `bash tools/soak.sh --minutes 60` is the long run, docs/reliability.md);
#   2. tools/sanitize.sh address: the unit and integration suites and the fuzz smokes under
#      AddressSanitizer + UndefinedBehaviorSanitizer (build-asan/);
#   3. tools/sanitize.sh thread: the threaded parts under ThreadSanitizer (build-tsan/).
# Each step runs even when an earlier one failed, so that one run shows everything.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup-debian.sh
bash tools/build.sh
status=0
(
  cd build
  ctest --output-on-failure -j "$(nproc)" --timeout 600
) || status=$?
# The unit's sandbox score from install.layout (tests/install), shown even when every test passed.
if [ -f build/install-test/security.txt ]; then
  echo "systemd-analyze security --offline=yes diminishd.service (unsatisfied checks only):"
  grep -E '✗|Overall exposure' build/install-test/security.txt || true
fi
bash tools/sanitize.sh address || status=$?
bash tools/sanitize.sh thread || status=$?
exit "$status"
