#!/usr/bin/env bash
# The setup page's cost on the frame path (docs/web.md): diminishd diminishing the ViSP cube with a
# pasted box (a live replay, output null), measured with 0 and with N preview clients (MJPEG
# streams of the output, read as fast as they come), alternately 0, N, 0, N so that drift shows.
# Each phase lasts SECONDS; the figures are the daemon's own (status.source.latency: the frame
# path's time per frame over the last 512 frames, read at the end of the phase, and the frames
# processed and dropped during it). Prints a table and the ratio of the medians.
#
#   bash tools/bench-web.sh [--bin build/bin] [--tests-bin build/tests] [--clients 3] [--seconds 40] [--out DIR]
#
# Needs the build (diminishd, diminishctl, diminish, diminish_occluded_sequence), Debian's
# visp-images-data, curl and jq. Run it on a quiet machine: other load moves the figures.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
bin=$here/build/bin tests_bin=$here/build/tests clients=3 seconds=40 out=/tmp/diminish-bench-web
while [ $# -gt 0 ]; do
  case "$1" in
    --bin) bin=$2; shift 2 ;;
    --tests-bin) tests_bin=$2; shift 2 ;;
    --clients) clients=$2; shift 2 ;;
    --seconds) seconds=$2; shift 2 ;;
    --out) out=$2; shift 2 ;;
    -h|--help) sed -n '2,12p' "$0"; exit 0 ;;
    *) echo "bench-web: unknown argument $1" >&2; exit 2 ;;
  esac
done
cube=${DIMINISH_VISP_IMAGES_DIR:-/usr/share/visp-images-data/ViSP-images}/cube
intrinsics=$here/config/demo/visp-cube-intrinsics.txt
[ -d "$cube" ] || { echo "bench-web: no $cube (visp-images-data)" >&2; exit 2; }
for tool in curl jq; do command -v $tool >/dev/null || { echo "bench-web: $tool is missing" >&2; exit 2; }; done

rm -rf "$out"
mkdir -p "$out/state/models"
echo "bench-web: capturing the model and pasting the box (frames 56-79)" >&2
"$bin/diminish" capture "$cube" --intrinsics "$intrinsics" --end 56 -o "$out/state/models/cube.t3dm" -q >"$out/prepare.log" 2>&1
"$tests_bin/diminish_occluded_sequence" "$cube" "$intrinsics" "$out/state/models/cube.t3dm" 56 80 270,200,70,90 "$out/box" \
  >>"$out/prepare.log" 2>&1
sock=$out/ctl.sock
cat >"$out/diminishd.toml" <<TOML
[store]
state_dir = "$out/state"
[daemon]
socket = "$sock"
source = "$out/box/occluded"
intrinsics = "$intrinsics"
replay_mode = "live"
replay_loop = true
model = "cube"
output = "null"
[web]
listen = "127.0.0.1:0"
TOML
"$bin/diminishd" --config "$out/diminishd.toml" >"$out/diminishd.log" 2>&1 </dev/null &
daemon=$!
curls=()
cleanup() {
  for c in "${curls[@]}"; do kill "$c" 2>/dev/null || true; done
  kill "$daemon" 2>/dev/null || true
  wait 2>/dev/null || true
}
trap cleanup EXIT
ctl() { "$bin/diminishctl" --socket "$sock" --timeout 60 "$@"; }
url=""
for _ in $(seq 120); do
  url=$(ctl --json status 2>/dev/null | jq -r '.web.url // empty' || true)
  [ -n "$url" ] && break
  sleep 0.5
done
[ -n "$url" ] || { echo "bench-web: the daemon did not come up (see $out/diminishd.log)" >&2; exit 1; }
ctl diminish on >/dev/null
ctl roi set --rois "$(jq -c .rois "$out/box/roi.json")" >/dev/null
for _ in $(seq 120); do
  [ "$(ctl --json status | jq -r '.diminish.pipeline_state // empty')" = tracking ] && break
  sleep 0.5
done

echo "| phase | preview clients | frame path p50 (ms) | p99 (ms) | frames processed / s | dropped | preview frames received |"
echo "|---|---|---|---|---|---|---|"
declare -a p50_without p50_with
phase=0
for n in 0 "$clients" 0 "$clients"; do
  phase=$((phase + 1))
  curls=()
  for ((i = 0; i < n; i++)); do
    curl -s -N --max-time $((seconds + 10)) "${url}api/preview.mjpeg?view=output" -o "$out/stream-$phase-$i.mjpeg" &
    curls+=($!)
  done
  before=$(ctl --json status)
  sleep "$seconds"
  after=$(ctl --json status)
  for c in "${curls[@]}"; do kill "$c" 2>/dev/null || true; done
  # Only the clients: a bare `wait` would wait for the daemon too.
  [ ${#curls[@]} -eq 0 ] || wait "${curls[@]}" 2>/dev/null || true
  received=0
  for ((i = 0; i < n; i++)); do
    received=$((received + $(grep -c -a -- '--frame' "$out/stream-$phase-$i.mjpeg" || true)))
  done
  p50=$(jq -r '.source.latency.p50_ms' <<<"$after")
  p99=$(jq -r '.source.latency.p99_ms' <<<"$after")
  processed=$(( $(jq -r '.source.frames_processed' <<<"$after") - $(jq -r '.source.frames_processed' <<<"$before") ))
  dropped=$(( $(jq -r '.source.frames_dropped' <<<"$after") - $(jq -r '.source.frames_dropped' <<<"$before") ))
  printf '| %d | %d | %.2f | %.2f | %.1f | %d | %d |\n' "$phase" "$n" "$p50" "$p99" "$(awk -v a="$processed" -v s="$seconds" 'BEGIN { print a / s }')" \
    "$dropped" "$received"
  if [ "$n" = 0 ]; then p50_without+=("$p50"); else p50_with+=("$p50"); fi
done
awk -v a="${p50_without[0]}" -v b="${p50_without[1]}" -v c="${p50_with[0]}" -v d="${p50_with[1]}" -v n="$clients" \
  'BEGIN { w = (a + b) / 2; p = (c + d) / 2; printf "\nframe-path median latency: %.2f ms without preview, %.2f ms with %d preview clients: x%.3f (%+.1f%%)\n", w, p, n, p / w, (p / w - 1) * 100 }'
