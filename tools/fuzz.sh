#!/usr/bin/env bash
# Runs the libFuzzer targets (tests/fuzz, docs/reliability.md) with AddressSanitizer and
# UndefinedBehaviorSanitizer, and prints a table: executions, coverage, corpus, findings.
#
#   bash tools/fuzz.sh [--seconds S | --runs N] [--seed N] [--bin DIR] [--out DIR] [--smoke] [TARGET...]
#
# Without --bin it first builds the targets into build-fuzz/ (clang-16, DIMINISH_FUZZ=ON,
# DIMINISH_SANITIZE=address,undefined). Each target first replays its regression inputs
# (tests/fuzz/regressions/TARGET, every crash found so far), then fuzzes from the checked-in seeds
# (tests/fuzz/corpus/TARGET) into a working corpus under OUT (default out/fuzz), so the checked-in
# corpus never grows by itself. A crash, leak, timeout or out-of-memory leaves its input in
# OUT/artifacts/TARGET/ and makes the exit status 1. --smoke (CTest's fuzz label) is the same
# with a short default time and a fixed seed (1), so that what CI finds it finds again on the
# next run; without --smoke or --seed each run draws a new seed. No TARGET: every target.
set -euo pipefail
caller=$PWD
cd "$(dirname "$0")/.."
root=$(pwd)
seconds=""
runs=""
bin=""
out="$root/out/fuzz"
smoke=0
seed=""
targets=()
while [ $# -gt 0 ]; do
  case "$1" in
    --seconds) seconds="$2"; shift 2 ;;
    --runs) runs="$2"; shift 2 ;;
    --seed) seed="$2"; shift 2 ;;
    --bin) bin="$2"; case "$bin" in /*) ;; *) bin="$caller/$bin" ;; esac; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    --smoke) smoke=1; shift ;;
    -h|--help) sed -n '2,15p' "$0"; exit 0 ;;
    -*) echo "fuzz.sh: unknown option $1" >&2; exit 2 ;;
    *) targets+=("$1"); shift ;;
  esac
done
case "$out" in /*) ;; *) out="$caller/$out" ;; esac  # the targets run from inside it
if [ -z "$seconds" ] && [ -z "$runs" ]; then seconds=$([ "$smoke" = 1 ] && echo 30 || echo 300); fi
if [ -z "$seed" ] && [ "$smoke" = 1 ]; then seed=1; fi
all_targets=(fuzz_model_file fuzz_image_decode fuzz_config fuzz_calibration_json fuzz_datasets fuzz_pixel_conversion
  fuzz_control_protocol fuzz_web_request)
[ ${#targets[@]} -gt 0 ] || targets=("${all_targets[@]}")

if [ -z "$bin" ]; then
  command -v clang++-16 >/dev/null || { echo "fuzz.sh: clang++-16 is missing (bash tools/setup-debian.sh)" >&2; exit 2; }
  cmake -S . -B build-fuzz -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_C_COMPILER=clang-16 \
    -DCMAKE_CXX_COMPILER=clang++-16 -DDIMINISH_FUZZ=ON -DDIMINISH_SANITIZE=address,undefined >/dev/null
  cmake --build build-fuzz -j "$(nproc)" --target "${targets[@]}"
  bin="$root/build-fuzz/fuzz"
fi

# Leaks count as findings; UBSan stops at the first report, with its stack.
export ASAN_OPTIONS="${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=1:symbolize=1}"
export UBSAN_OPTIONS="${UBSAN_OPTIONS:-halt_on_error=1:print_stacktrace=1}"

mkdir -p "$out"
# The targets write their inputs to files in a scratch folder of TMPDIR: keep them under OUT.
export TMPDIR="$out/tmp"
mkdir -p "$TMPDIR"
summary="$out/summary.md"
{
  echo "| target | executions | exec/s | coverage (cov) | features (ft) | corpus | findings |"
  echo "|---|---|---|---|---|---|---|"
} >"$summary"
status=0
for t in "${targets[@]}"; do
  exe="$bin/$t"
  [ -x "$exe" ] || { echo "fuzz.sh: $exe is not built" >&2; exit 2; }
  seeds="$root/tests/fuzz/corpus/$t"
  work="$out/corpus/$t"
  artifacts="$out/artifacts/$t"
  log="$out/$t.log"
  mkdir -p "$work" "$artifacts"
  regressions=("$root/tests/fuzz/regressions/$t"/*)
  if [ -e "${regressions[0]}" ]; then
    if ! "$exe" -timeout=25 "${regressions[@]}" >"$out/$t.regressions.log" 2>&1; then
      echo "fuzz.sh: $t fails on a regression input (see $out/$t.regressions.log)" >&2
      status=1
      echo "| $t | - | - | - | - | - | regression input fails |" >>"$summary"
      continue
    fi
  fi
  limit=(-max_total_time="${seconds:-0}")
  [ -n "$runs" ] && limit=(-runs="$runs")
  [ -n "$seed" ] && limit+=(-seed="$seed")
  result="none"
  # libFuzzer writes new inputs into the first corpus folder only.
  if ! (cd "$out" && "$exe" "${limit[@]}" -timeout=25 -rss_limit_mb=4096 -print_final_stats=1 \
        -artifact_prefix="$artifacts/" "$work" "$seeds") >"$log" 2>&1; then
    status=1
    result="$(ls "$artifacts" | head -3 | tr '\n' ' ')(see $log)"
  fi
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
  rate=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$log" | tail -1)
  cov=$(grep -oE 'cov: [0-9]+' "$log" | tail -1 | cut -d' ' -f2)
  ft=$(grep -oE 'ft: [0-9]+' "$log" | tail -1 | cut -d' ' -f2)
  corpus=$(find "$work" -type f | wc -l)
  echo "| $t | ${execs:-?} | ${rate:-?} | ${cov:-?} | ${ft:-?} | $corpus | $result |" >>"$summary"
done
cat "$summary"
exit "$status"
