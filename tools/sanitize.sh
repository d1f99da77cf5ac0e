#!/usr/bin/env bash
# The sanitizer suites (docs/reliability.md), each in a build folder of its own:
#
#   bash tools/sanitize.sh address   # build-asan/: clang-16, AddressSanitizer + UndefinedBehaviorSanitizer
#                                    # (-fno-sanitize-recover), libFuzzer coverage; runs the unit and
#                                    # integration suites, then the fuzz smokes (30 s per target)
#   bash tools/sanitize.sh thread    # build-tsan/: clang-16, ThreadSanitizer; runs the tests of the
#                                    # threaded parts (daemon engine and capture thread, the renderer's
#                                    # loader thread, the colour-ratio worker)
#
# Every report fails the test it happens in. Tests the sanitizer build cannot run skip with 77 and
# show as skipped in CTest's summary, as in the normal build. The long real-data accuracy runs
# that the address suite leaves to the normal build are listed, with why, in
# tests/sanitizers/asan-skip.txt and printed before the run; nothing is left out silently.
set -euo pipefail
cd "$(dirname "$0")/.."
kind="${1:-}"
jobs="$(nproc)"
common=(-G Ninja -DCMAKE_C_COMPILER=clang-16 -DCMAKE_CXX_COMPILER=clang++-16
  # -O1 with line tables: stacks that name the line, at a fraction of RelWithDebInfo's build time.
  -DCMAKE_BUILD_TYPE=Sanitize "-DCMAKE_CXX_FLAGS_SANITIZE=-O1 -gline-tables-only" "-DCMAKE_C_FLAGS_SANITIZE=-O1 -gline-tables-only")
command -v clang++-16 >/dev/null || { echo "sanitize.sh: clang++-16 is missing (bash tools/setup-debian.sh)" >&2; exit 2; }
supp="$(pwd)/tests/sanitizers"
# Stacks with function names and lines (llvm-16 has the symbolizer).
export ASAN_SYMBOLIZER_PATH=/usr/lib/llvm-16/bin/llvm-symbolizer TSAN_SYMBOLIZER_PATH=/usr/lib/llvm-16/bin/llvm-symbolizer
# Mesa's DRI driver (llvmpipe here) is dlopen()ed by EGL and dlclose()d at eglTerminate: what its
# static caches still held then shows up as leaked from an "<unknown module>" that no suppression
# can name. Loaded up front, the driver stays mapped until exit and LeakSanitizer sees those
# blocks as reachable, as they are. Only the sanitizer runs do this.
mesa_driver="/usr/lib/$(gcc -print-multiarch)/dri/swrast_dri.so"
preload_mesa=()
[ -f "$mesa_driver" ] && preload_mesa=(env "LD_PRELOAD=$mesa_driver${LD_PRELOAD:+:$LD_PRELOAD}")
case "$kind" in
  address)
    cmake -S . -B build-asan "${common[@]}" -DDIMINISH_SANITIZE=address,undefined -DDIMINISH_FUZZ=ON
    cmake --build build-asan -j "$jobs"
    export ASAN_OPTIONS="detect_leaks=1:abort_on_error=1:detect_stack_use_after_return=0"
    export LSAN_OPTIONS="suppressions=$supp/lsan.supp:print_suppressions=0"
    export UBSAN_OPTIONS="halt_on_error=1:print_stacktrace=1"
    cd build-asan
    skip="$(grep -v '^#' "$supp/asan-skip.txt" | paste -sd'|')"
    echo "sanitize.sh: not run under ASan (tests/sanitizers/asan-skip.txt says why): ${skip//|/ }"
    "${preload_mesa[@]}" ctest --output-on-failure -j "$jobs" --timeout 900 -L 'unit|integration|fuzz' -E "$skip"
    ;;
  thread)
    cmake -S . -B build-tsan "${common[@]}" -DDIMINISH_SANITIZE=thread
    cmake --build build-tsan -j "$jobs" --target diminishd diminishctl diminish diminish_occluded_sequence \
      test_daemon_integration test_render_gpu test_diminish_pipeline test_web_server test_worker test_core
    export TSAN_OPTIONS="halt_on_error=1:second_deadlock_stack=1:suppressions=$supp/tsan.supp"
    cd build-tsan
    # The driver stays loaded for TSan too: called_from_lib refuses a library that is unloaded.
    "${preload_mesa[@]}" ctest --output-on-failure -j "$jobs" --timeout 900 -R "$(grep -v '^#' "$supp/tsan-tests.txt" | paste -sd'|')"
    ;;
  *)
    echo "usage: bash tools/sanitize.sh address|thread" >&2
    exit 2
    ;;
esac
