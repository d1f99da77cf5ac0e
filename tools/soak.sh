#!/usr/bin/env bash
# Soak test of diminishd (issue 17): the appliance running for a long time the way a kiosk runs it,
# watched for growth.
#
#   bash tools/soak.sh --minutes N [--out DIR] [--bin DIR] [--warmup-minutes W]
#
#   --minutes N         how long to soak, counted from the moment the appliance is set up and
#                       diminishing (the setup before it takes a minute or two more)
#   --out DIR           where everything goes (default out/soak; emptied first)
#   --bin DIR           diminishd, diminishctl and diminish (default build/bin); the helper
#                       diminish_occluded_sequence is looked for in DIR/../tests
#   --warmup-minutes W  samples in the first W minutes are not judged (default 5 for runs of
#                       15 minutes or more, else 2); N - W must be at least 2
#
# What it does. It writes OUT/seq/frames: the ViSP cube sequence (Debian visp-images-data) with a
# textured box pasted into frames 56-79 (as `diminish run --paste-box` and the integration test
# make it: a model is captured offline on frames 0-55, tests/integration/make_occluded_sequence.cpp
# pastes the box with the poses it tracks), and frames 80-101 are frames 78-57 again, so that a
# replay looping over 56:102 swings back and forth like a camera that keeps moving instead of
# jumping from frame 79 to 56 each pass. Without the helper the frames stay clean (the summary
# says so). Then it starts diminishd with its own configuration (OUT/diminishd.toml: state
# directory OUT/state, a live replay of that folder, looping, output "null" so that nothing
# fills the disk and the output's cost is the same in the last minute as in the first) and
# drives it through diminishctl only:
#   setup   capture on frames 0-55 (`replay 0:56`, `capture start`, `capture stop` before the
#           replay wraps), `model save soak-ref`, `replay 56:102`, `diminish on`, `roi place` on
#           the box;
#   loop    every 5 s a few short clients (status, status --json, model list, version); a
#           `diminishctl subscribe` client started, killed after about 20 s, started again; ROI
#           changes (roi place, roi adjust, roi set) every 30 s; diminish off/on with a snapshot
#           every 60 s; every 2 minutes a new capture saved under a new name, then `model load
#           soak-ref` (the setup's model) before diminishing again, and the oldest saved capture
#           deleted so that two stay besides soak-ref. Why diminish with soak-ref and not with the
#           new capture: a live replay's capture keeps 6 to 12 keyframes depending on which frames
#           it got, and the model in use (its images, features, index and textures: about 3 MB a
#           keyframe) is live memory, so RSS compared across two different models measures the
#           models, not a leak (a 60-minute run did: 303 -> 317 MiB with a 6- then a 12-keyframe
#           model). Each capture is still built, saved, loaded and deleted; only the model
#           diminished with is the same one in the first and the last minute. (A run shorter than 15 minutes scales these down:
#           ROI every 20 s, toggles every 40 s, two captures in the warm-up and one in the middle of
#           the judged part). The first two captures after the setup always fall in the warm-up.
# A sampler reads the daemon every 10 s: VmRSS and Threads from /proc/PID/status, the number of
# entries in /proc/PID/fd, and from `diminishctl --json status` the state, source.frames_processed,
# frames_dropped, source.latency (p50, p99 over the last 512 frames), source.texture_bytes and
# memory.heap_in_use_bytes / heap_free_bytes (live and free heap: RSS that grows while the heap in
# use stays flat is memory freed but still resident, not a leak): OUT/samples.csv. What the driver
# did, with each command's exit status: OUT/events.csv. The daemon's log: OUT/diminishd.log; the
# subscribe clients' events: OUT/subscribe.jsonl.
#
# At the end it stops the daemon with SIGTERM and checks (OUT/summary.md, and stdout):
#   rss         the median RSS of the last minute is at most 2% above the median of the first
#               minute after the warm-up
#   fds,threads the largest count after the warm-up is within 2 of the count at the end of the
#               warm-up (the median of its last minute); see FLAT_TOLERANCE below for why 2
#   latency     the median p99 of the last "steady" samples is at most 1.5 x that of the first
#               ones after the warm-up plus 2 ms (this machine is shared and noisy); see
#               steady_samples for which samples compare like with like
#   alive       the daemon process is there and answers status at the end, every sample was
#               answered, and no command of the driver lost its connection (diminishctl exit 3)
#   no-stall    frames_processed grew between every two consecutive samples taken while diminishing
#   diminishes  frames_diminished grew over the last minute (the output is still diminished)
#   exit        SIGTERM ends it with exit status 0 within 60 s
# Exit 0 when every check passes, 1 otherwise (the failed checks are named on stderr), 77 when
# the ViSP data is missing (a skip for CTest), 2 on bad usage or missing programs.
# Progress goes to stderr; stdout is the summary. Needs jq, flock and awk besides the project's
# programs.
set -euo pipefail

ROOT=$(cd "$(dirname "$0")/.." && pwd)
MINUTES="" OUT="" BIN="" WARMUP=""
usage() {
  sed -n '2,13p' "$0" | sed 's/^# \{0,1\}//' >&2
  exit 2
}
while [ $# -gt 0 ]; do
  case "$1" in
    --minutes) MINUTES=${2:-}; shift 2 ;;
    --out) OUT=${2:-}; shift 2 ;;
    --bin) BIN=${2:-}; shift 2 ;;
    --warmup-minutes) WARMUP=${2:-}; shift 2 ;;
    -h|--help) usage ;;
    *) echo "soak: unknown argument '$1'" >&2; usage ;;
  esac
done
[[ "$MINUTES" =~ ^[0-9]+$ ]] && [ "$MINUTES" -ge 3 ] || { echo "soak: --minutes N (a whole number, at least 3) is required" >&2; usage; }
if [ -z "$WARMUP" ]; then
  if [ "$MINUTES" -ge 15 ]; then WARMUP=5; else WARMUP=2; fi
fi
[[ "$WARMUP" =~ ^[0-9]+$ ]] && [ $((MINUTES - WARMUP)) -ge 2 ] ||
  { echo "soak: --warmup-minutes must be a whole number at least 2 below --minutes" >&2; exit 2; }
# Relative paths are the caller's; the defaults are the repository's.
abspath() { case "$1" in /*) echo "$1" ;; *) echo "$PWD/$1" ;; esac; }
OUT=$(abspath "${OUT:-$ROOT/out/soak}")
BIN=$(abspath "${BIN:-$ROOT/build/bin}")

VISP=${DIMINISH_VISP_IMAGES_DIR:-/usr/share/visp-images-data/ViSP-images}
CUBE=$VISP/cube
INTRINSICS=$ROOT/config/demo/visp-cube-intrinsics.txt
if [ ! -d "$CUBE" ]; then
  echo "soak: skipped: no $CUBE (apt-get install visp-images-data)" >&2
  exit 77
fi
for p in diminishd diminishctl diminish; do
  [ -x "$BIN/$p" ] || { echo "soak: no $BIN/$p (build it first: bash tools/build.sh)" >&2; exit 2; }
done
for p in jq flock awk; do
  command -v "$p" >/dev/null || { echo "soak: needs $p (tools/setup-debian.sh installs it)" >&2; exit 2; }
done
CTL=$BIN/diminishctl
OCCLUDER=$(abspath "$BIN/../tests/diminish_occluded_sequence")

TOTAL_S=$((MINUTES * 60))
WARM_S=$((WARMUP * 60))
SAMPLE_S=10
CLIENT_EVERY_S=5
# Two captures after the setup's fall inside the warm-up: the daemon reaches its full set of
# threads and its allocator its working size only once captures have run beside a diminish
# pipeline, and that is not growth. (Measured, one capture after another with diminish on:
# 11 threads idle, 17 from the first capture on; RSS 335 MB after the first, 395 MB after the
# second, then +0.05, +0.0, +0.1, +0.4, +0.8, +1.7 MB for the next six.)
CAPTURE_AT=()  # seconds since T0
if [ "$MINUTES" -ge 15 ]; then
  ROI_EVERY_S=30 TOGGLE_EVERY_S=60
  for ((t = 120; t < TOTAL_S - 30; t += 120)); do CAPTURE_AT+=("$t"); done
else
  # Short runs: the same activities, denser; two captures in the warm-up and one in the middle of
  # the judged part, so that its first and last minutes both have steady samples.
  ROI_EVERY_S=20 TOGGLE_EVERY_S=40
  CAPTURE_AT=($((WARM_S / 4)) $((WARM_S * 3 / 4)) $(((WARM_S + TOTAL_S) / 2)))
fi
# The latency window of status (source.latency) is the last 512 frames (daemon/engine.h).
LATENCY_WINDOW_FRAMES=512
# The fds and threads tolerance. When the sampler reads /proc (under LOCK, so no short command of
# the driver is in flight), the soak itself may hold at most one connection open besides: the
# subscribe client, or the `capture stop` that waits for its model to be built (the subscribe
# client is ended before each capture), and the daemon may not yet have closed the connection of
# a client that has just exited: +2 fds. Threads: the diminish pipeline's photometric worker goes
# with the pipeline when a new model is set and comes back with the first diminished frame (-1),
# and the capture's bundle adjustment runs on threads of its own that are gone when it ends. A
# leak of one fd or thread per client, capture, ROI change or toggle grows far past 2 within
# minutes (a 5-minute run has hundreds of connections), so 2 hides none.
FLAT_TOLERANCE=2

rm -rf "$OUT"
mkdir -p "$OUT/state"
# A socket path must fit sun_path (108 bytes): a long OUT gets it in a folder of its own under /tmp.
SOCK=$OUT/ctl.sock
if [ ${#SOCK} -gt 100 ]; then
  SOCK_DIR=$(mktemp -d /tmp/diminish-soak-XXXXXX)
  SOCK=$SOCK_DIR/ctl.sock
fi
LOCK=$OUT/.sample.lock
: >"$LOCK"
SAMPLES=$OUT/samples.csv
EVENTS=$OUT/events.csv
echo "t_s,soak_s,phase,rss_kib,fds,threads,state,frames_processed,frames_dropped,p50_ms,p99_ms,texture_bytes,latency_frames,frames_read,frames_diminished,pipeline_state,answered,heap_in_use_kib,heap_free_kib" >"$SAMPLES"
echo "t_s,soak_s,event,rc,frames_processed,detail" >"$EVENTS"

log() { printf 'soak: %s\n' "$*" >&2; }
now_us() { local t=$EPOCHREALTIME; echo "${t/./}"; }
START_US=$(now_us)
T0_US=""  # the end of the setup: soak_s counts from here (OUT/.t0 tells the sampler)
elapsed() {  # seconds since start (and since T0) with one decimal: "t soak"
  local n
  n=$(now_us)
  [ -n "$T0_US" ] || [ ! -s "$OUT/.t0" ] || T0_US=$(cat "$OUT/.t0")
  awk -v n="$n" -v s="$START_US" -v t0="$T0_US" 'BEGIN { printf "%.1f %s\n", (n - s) / 1e6, t0 == "" ? "" : sprintf("%.1f", (n - t0) / 1e6) }'
}
soak_s() {  # whole seconds since T0 (0 before it)
  if [ -z "$T0_US" ]; then echo 0; else echo $((($(now_us) - T0_US) / 1000000)); fi
}

DPID="" SAMPLER_PID="" SUB_PID="" SUB_SINCE=0
LOST=0        # driver commands that lost the daemon (diminishctl exit 3)
REFUSED=0     # driver commands the daemon refused (exit 1), e.g. an ROI with no surface under it
declare -A COUNT=()
cleanup() {
  for pid in "$SUB_PID" "$SAMPLER_PID"; do
    [ -n "$pid" ] && kill "$pid" 2>/dev/null || true
  done
  if [ -n "$DPID" ] && kill -0 "$DPID" 2>/dev/null; then
    kill -TERM "$DPID" 2>/dev/null || true
    sleep 2
    kill -KILL "$DPID" 2>/dev/null || true
  fi
  [ -n "${SOCK_DIR:-}" ] && rm -rf "$SOCK_DIR"
  return 0
}
trap cleanup EXIT

# event NAME RC [FRAMES_PROCESSED] [DETAIL]: one line of events.csv.
event() {
  local t s detail=${4:-}
  read -r t s < <(elapsed)
  detail=${detail//$'\n'/ }
  detail=${detail//,/;}
  echo "$t,$s,$1,$2,${3:-},${detail:0:200}" >>"$EVENTS"
}

# ctl ARGS...: one short diminishctl command, under the sampling lock (the sampler reads /proc
# between commands, never during one). Sets CTL_RC and CTL_OUT (stdout); never fails the script.
ctl() {
  local err=$OUT/.ctl.err
  CTL_RC=0
  CTL_OUT=$({ flock 8 && "$CTL" --socket "$SOCK" --timeout 30 "$@"; } 8>"$LOCK" 2>"$err") || CTL_RC=$?
  CTL_ERR=$(head -c 300 "$err" 2>/dev/null || true)
  case "$CTL_RC" in
    0) ;;
    1) REFUSED=$((REFUSED + 1)) ;;
    3) LOST=$((LOST + 1)) ;;
  esac
  return 0
}
# ctl_logged NAME ARGS...: ctl, with an events.csv line.
ctl_logged() {
  local name=$1
  shift
  ctl "$@"
  COUNT[$name]=$((${COUNT[$name]:-0} + 1))
  [ "$CTL_RC" = 0 ] || COUNT[$name-failed]=$((${COUNT[$name-failed]:-0} + 1))
  event "$name" "$CTL_RC" "" "$* ${CTL_ERR}"
}
# status_get JQ: one field of status into STATUS_VALUE (empty when the daemon does not answer).
# Not in $(...): the counts ctl keeps must stay in this shell.
status_get() {
  ctl --json status
  STATUS_VALUE=""
  if [ "$CTL_RC" = 0 ]; then STATUS_VALUE=$(jq -r "$1 // empty" <<<"$CTL_OUT"); fi
  return 0
}

# ---- the sequence ----

make_sequence() {
  local seq=$OUT/seq i src
  mkdir -p "$seq/frames"
  OCCLUDED=""
  if [ -x "$OCCLUDER" ]; then
    log "pasting the box into frames 56-79 (offline capture on 0-55, then $(basename "$OCCLUDER"))"
    if "$BIN/diminish" capture "$CUBE" --intrinsics "$INTRINSICS" --end 56 -o "$seq/base.t3dm" -q >"$seq/prepare.log" 2>&1 &&
      "$OCCLUDER" "$CUBE" "$INTRINSICS" "$seq/base.t3dm" 56 80 270,200,70,90 "$seq/box" >>"$seq/prepare.log" 2>&1; then
      OCCLUDED=$seq/box/occluded
    else
      log "the box could not be pasted (see $seq/prepare.log): clean frames 56-79"
    fi
  else
    log "no $OCCLUDER: clean frames 56-79 (no box to remove)"
  fi
  frame_file() {  # the file of frame $1 (0-79)
    if [ "$1" -ge 56 ] && [ -n "$OCCLUDED" ]; then printf '%s/%06d.png' "$OCCLUDED" "$1"; else printf '%s/image.%04d.pgm' "$CUBE" "$1"; fi
  }
  for i in $(seq 0 101); do
    if [ "$i" -le 79 ]; then src=$(frame_file "$i"); else src=$(frame_file $((158 - i))); fi  # 80..101 -> 78..57
    ln -s "$src" "$seq/frames/$(printf '%06d' "$i").${src##*.}"
  done
}

# ---- the sampler (a background process) ----

sample_once() {
  local t s phase rss="" threads="" fds="" fields answered=1 heap=","
  read -r t s < <(elapsed)
  if [ -z "$s" ]; then phase=setup
  elif awk -v s="$s" -v w="$WARM_S" 'BEGIN { exit !(s < w) }'; then phase=warmup
  else phase=soak; fi
  {
    flock 8
    if [ -r "/proc/$DPID/status" ]; then
      rss=$(awk '/^VmRSS:/ { print $2 }' "/proc/$DPID/status" 2>/dev/null || true)
      threads=$(awk '/^Threads:/ { print $2 }' "/proc/$DPID/status" 2>/dev/null || true)
      fds=$(find "/proc/$DPID/fd" -mindepth 1 -maxdepth 1 2>/dev/null | wc -l)
    fi
  } 8>"$LOCK"
  local json
  if json=$("$CTL" --socket "$SOCK" --timeout 10 --json status 2>/dev/null); then
    fields=$(jq -r '[.state, .source.frames_processed, .source.frames_dropped, .source.latency.p50_ms, .source.latency.p99_ms,
                     .source.texture_bytes, .source.latency.frames, .source.frames_read, .diminish.frames_diminished,
                     .diminish.pipeline_state] | map(. // "" | tostring) | join(",")' <<<"$json")
    heap=$(jq -r '[.memory.heap_in_use_bytes, .memory.heap_free_bytes] | map(if . == null then "" else (. / 1024 | floor | tostring) end) | join(",")' <<<"$json")
  else
    answered=0
    fields="unanswered,,,,,,,,,"
  fi
  echo "$t,$s,$phase,$rss,$fds,$threads,$fields,$answered,$heap" >>"$SAMPLES"
}

sampler() {
  local k=0 next now wait_us
  while [ ! -e "$OUT/.stop" ] && [ -d "/proc/$DPID" ]; do
    sample_once
    k=$((k + 1))
    next=$((START_US + k * SAMPLE_S * 1000000))
    now=$(now_us)
    while [ "$next" -le "$now" ]; do k=$((k + 1)); next=$((START_US + k * SAMPLE_S * 1000000)); done  # a late sample: skip ahead
    wait_us=$((next - now))
    sleep "$((wait_us / 1000000)).$(printf '%06d' $((wait_us % 1000000)))"
  done
}

# ---- the driver ----

subscriber_start() {
  "$CTL" --socket "$SOCK" subscribe >>"$OUT/subscribe.jsonl" 2>&1 &
  SUB_PID=$!
  SUB_SINCE=$(soak_s)
  COUNT[subscribe]=$((${COUNT[subscribe]:-0} + 1))
}
subscriber_stop() {
  if [ -n "$SUB_PID" ]; then
    kill "$SUB_PID" 2>/dev/null || true
    wait "$SUB_PID" 2>/dev/null || true
    SUB_PID=""
  fi
}

# Waits (up to $2 s) until status's diminish.pipeline_state is "tracking".
wait_tracking() {
  local deadline=$(($(now_us) + $1 * 1000000))
  while [ "$(now_us)" -lt "$deadline" ]; do
    status_get .diminish.pipeline_state
    [ "$STATUS_VALUE" = tracking ] && return 0
    sleep 0.5
  done
  return 1
}

ROI_STEP=0
# The ROI on the box: a cylinder on the surface under the box's pixel (what the box stands on).
place_roi() {
  ctl_logged roi-place roi place $((270 + ${1:-0})) 200 --radius 45 --height 100
}

# A capture on frames 0-55 of the live replay, stopped before the replay wraps back to frame 0;
# saved as $1; then, when $2 names a saved model, that one is loaded to diminish with. Returns
# non-zero when the capture built no model.
capture_model() {
  local name=$1 diminish_with=${2:-} r0 r deadline ok=0
  subscriber_stop
  ctl_logged replay replay 0:56
  status_get .source.frames_read
  r0=$STATUS_VALUE
  ctl_logged capture-start capture start
  if [ "$CTL_RC" = 0 ]; then
    # 56 frames at the replay's 30 fps are 1.9 s; stop at 50 read since the replay began.
    deadline=$(($(now_us) + 30 * 1000000))
    while [ "$(now_us)" -lt "$deadline" ]; do
      status_get .source.frames_read
      r=$STATUS_VALUE
      [ -n "$r" ] && [ -n "$r0" ] && [ $((r - r0)) -ge 50 ] && break
      sleep 0.1
    done
    CTL_RC=0
    CTL_OUT=$("$CTL" --socket "$SOCK" --timeout 600 --json capture stop 2>"$OUT/.ctl.err") || CTL_RC=$?
    [ "$CTL_RC" = 3 ] && LOST=$((LOST + 1))
    COUNT[capture]=$((${COUNT[capture]:-0} + 1))
    local rc=$CTL_RC built
    built=$(jq -r '"\(.keyframes) keyframes, \(.vertices) vertices"' <<<"$CTL_OUT" 2>/dev/null || true)
    [ "$rc" = 0 ] || built=$(head -c 300 "$OUT/.ctl.err")
    status_get .source.frames_processed
    event capture-end "$rc" "$STATUS_VALUE" "$built"
    if [ "$rc" = 0 ]; then ok=1; else COUNT[capture-failed]=$((${COUNT[capture-failed]:-0} + 1)); fi
  fi
  if [ "$ok" = 1 ]; then ctl_logged model-save model save "$name"; fi
  if [ -n "$diminish_with" ]; then ctl_logged model-load model load "$diminish_with"; fi
  ctl_logged replay replay 56:102
  ctl_logged diminish-on diminish on
  wait_tracking 30 || event tracking-wait 1 "" "not tracking 30 s after diminish on"
  place_roi 0
  [ "$ok" = 1 ]
}

change_roi() {
  ROI_STEP=$((ROI_STEP + 1))
  case $((ROI_STEP % 4)) in
    0) place_roi 0 ;;
    1) ctl_logged roi-adjust roi adjust --radius-delta 0.002 --move 0.001,0,0 ;;
    2) place_roi 12 ;;
    3)  # roi set: the current ROI, as a list, sent back (what a GUI that edits ROIs does)
      status_get '.rois | tojson'
      if [ -n "$STATUS_VALUE" ] && [ "$STATUS_VALUE" != "[]" ]; then ctl_logged roi-set roi set --rois "$STATUS_VALUE"; else place_roi 0; fi
      ;;
  esac
}

toggle_diminish() {
  ctl_logged diminish-off diminish off
  sleep 1
  ctl_logged diminish-on diminish on
  ctl_logged snapshot snapshot soak  # one name: the state directory does not grow
}

clients() {
  ctl status
  ctl --json status
  ctl model list
  ctl version
  COUNT[clients]=$((${COUNT[clients]:-0} + 4))
  # The subscribe client lives about 20 s, then the next one starts.
  if [ -n "$SUB_PID" ] && [ $(($(soak_s) - SUB_SINCE)) -ge 20 ]; then
    subscriber_stop
  elif [ -z "$SUB_PID" ]; then
    subscriber_start
  fi
}

SAVED=()  # saved model names, oldest first
save_rotation() {  # keep two saved models: delete the oldest beyond that
  SAVED+=("$1")
  while [ ${#SAVED[@]} -gt 2 ]; do
    ctl_logged model-delete model delete "${SAVED[0]}"
    SAVED=("${SAVED[@]:1}")
  done
}

setup_failed() {
  log "setup failed: $1"
  echo "soak: setup failed: $1 (see $OUT/diminishd.log, $OUT/events.csv)"
  printf '# soak: setup failed\n\n%s\n' "$1" >"$OUT/summary.md"
  exit 1
}

# ---- run ----

make_sequence
cat >"$OUT/diminishd.toml" <<EOF
# Written by tools/soak.sh: the soak's own daemon.
[store]
state_dir = "$OUT/state"

[daemon]
socket = "$SOCK"
source = "$OUT/seq/frames"
intrinsics = "$INTRINSICS"
replay_mode = "live"
replay_loop = true
replay_range = "56:102"
output = "null"
EOF

log "starting $BIN/diminishd --config $OUT/diminishd.toml (log: $OUT/diminishd.log)"
"$BIN/diminishd" --config "$OUT/diminishd.toml" >"$OUT/diminishd.log" 2>&1 &
DPID=$!
sampler >>"$OUT/sampler.log" 2>&1 &  # not on stdout: nothing of it may outlive the script there
SAMPLER_PID=$!
"$CTL" --socket "$SOCK" wait idle --timeout 60 >/dev/null 2>&1 || setup_failed "the daemon did not come up"

MODEL_INDEX=0
capture_model soak-ref || setup_failed "the first capture built no model"
status_get .state
[ "$STATUS_VALUE" = diminishing ] || setup_failed "not diminishing after the setup (state: ${STATUS_VALUE:-no answer})"
T0_US=$(now_us)
echo "$T0_US" >"$OUT/.t0"
status_get .source.frames_processed
event soak-start 0 "$STATUS_VALUE" "warm-up $WARMUP min of $MINUTES"
log "set up and diminishing; soaking $MINUTES minutes (warm-up $WARMUP), samples in $SAMPLES"

next_client=0 next_roi=$ROI_EVERY_S next_toggle=$TOGGLE_EVERY_S next_capture=0 next_note=60
while :; do
  s=$(soak_s)
  [ "$s" -ge "$TOTAL_S" ] && break
  if [ "$next_capture" -lt ${#CAPTURE_AT[@]} ] && [ "$s" -ge "${CAPTURE_AT[$next_capture]}" ]; then
    MODEL_INDEX=$((MODEL_INDEX + 1))
    if capture_model "soak-$MODEL_INDEX" soak-ref; then save_rotation "soak-$MODEL_INDEX"; fi
    next_capture=$((next_capture + 1))
  elif [ "$s" -ge "$next_toggle" ]; then
    toggle_diminish
    next_toggle=$((next_toggle + TOGGLE_EVERY_S))
  elif [ "$s" -ge "$next_roi" ]; then
    change_roi
    next_roi=$((next_roi + ROI_EVERY_S))
  elif [ "$s" -ge "$next_client" ]; then
    clients
    next_client=$((s + CLIENT_EVERY_S))
  else
    if [ "$s" -ge "$next_note" ]; then
      log "$((s / 60)) of $MINUTES min: $(tail -n 1 "$SAMPLES")"
      next_note=$((next_note + 60))
    fi
    sleep 0.5
  fi
done
status_get .source.frames_processed
event soak-end 0 "$STATUS_VALUE" ""

# ---- the end: liveness, then SIGTERM ----

subscriber_stop
touch "$OUT/.stop"
wait "$SAMPLER_PID" 2>/dev/null || true
SAMPLER_PID=""
sample_once  # the last sample, with every client of the soak gone
ALIVE_DETAIL="" ALIVE=1
if [ ! -d "/proc/$DPID" ] || [ "$(awk '/^State:/ { print $2 }' "/proc/$DPID/status" 2>/dev/null)" = Z ]; then
  ALIVE=0
  ALIVE_DETAIL="the daemon process is gone"
else
  ctl status
  if [ "$CTL_RC" != 0 ]; then ALIVE=0; ALIVE_DETAIL="status did not answer at the end (exit $CTL_RC)"; fi
fi
# Samples taken during the setup may come before the daemon has opened its socket.
UNANSWERED=$(awk -F, 'NR > 1 && $3 != "setup" && $17 == 0' "$SAMPLES" | wc -l)
[ "$UNANSWERED" -eq 0 ] || { ALIVE=0; ALIVE_DETAIL="${ALIVE_DETAIL:+$ALIVE_DETAIL; }$UNANSWERED samples unanswered"; }
[ "$LOST" -eq 0 ] || { ALIVE=0; ALIVE_DETAIL="${ALIVE_DETAIL:+$ALIVE_DETAIL; }$LOST commands lost the daemon"; }
[ -n "$ALIVE_DETAIL" ] || ALIVE_DETAIL="pid $DPID up, status answered, every sample answered, no command lost the daemon"
STATE_DIR_KIB=$(du -sk "$OUT/state" | cut -f1)
MODELS_LEFT=$(find "$OUT/state/models" -name '*.t3dm' | wc -l)

EXIT_RC=""
if [ -d "/proc/$DPID" ]; then
  log "SIGTERM to diminishd ($DPID)"
  term_us=$(now_us)
  kill -TERM "$DPID" 2>/dev/null || true
  # Until it has exited (a zombie: State Z) or 60 s have passed; then reap it for its status.
  while [ "$(awk '/^State:/ { print $2 }' "/proc/$DPID/status" 2>/dev/null || echo Z)" != Z ] &&
    [ $(($(now_us) - term_us)) -lt 60000000 ]; do sleep 0.1; done
  [ "$(awk '/^State:/ { print $2 }' "/proc/$DPID/status" 2>/dev/null || echo Z)" = Z ] || { log "no exit 60 s after SIGTERM: SIGKILL"; kill -KILL "$DPID"; }
  EXIT_RC=0
  wait "$DPID" || EXIT_RC=$?
  EXIT_S=$(awk -v a="$term_us" -v b="$(now_us)" 'BEGIN { printf "%.1f", (b - a) / 1e6 }')
else
  wait "$DPID" || true
  EXIT_S=""
fi
DPID=""

# ---- the checks ----

# median: of the numbers on stdin (empty when none).
median() {
  sort -g | awk '{ v[NR] = $1 } END { if (NR == 0) exit; if (NR % 2) print v[(NR + 1) / 2]; else print (v[NR / 2] + v[NR / 2 + 1]) / 2 }'
}
# column NAME: the column's number in samples.csv.
column() { head -n 1 "$SAMPLES" | tr ',' '\n' | grep -nx "$1" | cut -d: -f1; }
# values COLUMN FROM TO: that column of the answered samples with FROM <= soak_s < TO.
values() {
  awk -F, -v c="$(column "$1")" -v from="$2" -v to="$3" \
    'NR > 1 && $2 != "" && $2 + 0 >= from && $2 + 0 < to && $c != "" { print $c }' "$SAMPLES"
}

# Steady samples: diminishing, with no capture's frames left in the latency window (512 frames
# since the last capture ended). A capture's frames (tracking, keyframes, the feed of a new
# session) cost more than diminished frames, and captures come at times that fall differently
# into the first and the last minute; diminish off/on does not matter here (passthrough frames
# are the cheapest, below the p99) and stays in. Prints "soak_s p99".
steady_samples() {
  awk -F, -v win="$LATENCY_WINDOW_FRAMES" -v warm="$WARM_S" -v ev="$EVENTS" '
    BEGIN { n = 0; while ((getline line < ev) > 0) { split(line, f, ","); if (f[3] == "capture-end" && f[5] != "") { ct[++n] = f[1] + 0; cf[n] = f[5] + 0 } } }
    NR > 1 && $2 != "" && $2 + 0 >= warm && $7 == "diminishing" && $11 != "" {
      last = -1; for (i = 1; i <= n; i++) if (ct[i] <= $1 + 0) last = cf[i]
      if (last < 0 || $8 - last >= win) print $2, $11
    }' "$SAMPLES"
}

CHECKS=()   # "name|value|limit|PASS or FAIL"
FAILED=()
check() {  # check NAME VALUE LIMIT OK(0/1)
  local verdict=PASS
  [ "$4" = 1 ] || { verdict=FAIL; FAILED+=("$1"); }
  CHECKS+=("$1|$2|$3|$verdict")
}
fmt() { awk -v x="$1" -v d="${2:-1}" 'BEGIN { if (x == "") print "-"; else printf "%." d "f", x }'; }

# RSS
rss_first=$(values rss_kib "$WARM_S" $((WARM_S + 60)) | median)
rss_last=$(values rss_kib $((TOTAL_S - 60)) $((TOTAL_S + 3600)) | median)
if [ -n "$rss_first" ] && [ -n "$rss_last" ]; then
  rss_growth=$(awk -v a="$rss_first" -v b="$rss_last" 'BEGIN { printf "%.2f", (b - a) * 100 / a }')
  ok=$(awk -v g="$rss_growth" 'BEGIN { print (g <= 2.0) ? 1 : 0 }')
  check rss "$(fmt "$(awk -v x="$rss_first" 'BEGIN { print x / 1024 }')") MiB -> $(fmt "$(awk -v x="$rss_last" 'BEGIN { print x / 1024 }')") MiB (${rss_growth}%)" \
    "<= +2% (last-minute vs first post-warm-up minute median)" "$ok"
else
  check rss "no samples" "<= +2%" 0
fi

# fds and threads
for what in fds threads; do
  ref=$(values "$what" $((WARM_S - 60)) "$WARM_S" | median)
  mapfile -t post < <(values "$what" "$WARM_S" $((TOTAL_S + 3600)))
  if [ -n "$ref" ] && [ ${#post[@]} -gt 0 ]; then
    max=$(printf '%s\n' "${post[@]}" | sort -g | tail -n 1)
    min=$(printf '%s\n' "${post[@]}" | sort -g | head -n 1)
    final=${post[-1]}
    ok=$(awk -v r="$ref" -v m="$max" -v t="$FLAT_TOLERANCE" 'BEGIN { d = m - r; if (d < 0) d = -d; print (d <= t) ? 1 : 0 }')
    check "$what" "end of warm-up $ref; after: max $max, min $min, final $final" "max within +-$FLAT_TOLERANCE of end of warm-up" "$ok"
  else
    check "$what" "no samples" "max within +-$FLAT_TOLERANCE" 0
  fi
done

# latency p99
mapfile -t steady < <(steady_samples)
k=$(( ${#steady[@]} / 2 ))
[ "$k" -gt 6 ] && k=6
if [ "$k" -ge 2 ]; then
  p99_first=$(printf '%s\n' "${steady[@]:0:k}" | awk '{ print $2 }' | median)
  p99_last=$(printf '%s\n' "${steady[@]: -k}" | awk '{ print $2 }' | median)
  first_span=$(printf '%s\n' "${steady[@]:0:k}" | awk 'NR == 1 { a = $1 } END { printf "%d-%d s", a, $1 }')
  last_span=$(printf '%s\n' "${steady[@]: -k}" | awk 'NR == 1 { a = $1 } END { printf "%d-%d s", a, $1 }')
  limit=$(awk -v a="$p99_first" 'BEGIN { printf "%.1f", 1.5 * a + 2 }')
  ok=$(awk -v a="$p99_last" -v l="$limit" 'BEGIN { print (a <= l) ? 1 : 0 }')
  check latency "p99 $(fmt "$p99_first") ms ($first_span) -> $(fmt "$p99_last") ms ($last_span); $k of ${#steady[@]} steady samples each" \
    "<= 1.5 x first + 2 ms = $limit ms" "$ok"
else
  check latency "only ${#steady[@]} steady samples after the warm-up" "<= 1.5 x first + 2 ms (needs 4 steady samples)" 0
fi

# alive
check alive "$ALIVE_DETAIL" "pid there, status answers" "$ALIVE"

# no stall: frames_processed grew between consecutive samples both taken while diminishing.
read -r intervals stalls stall_at < <(awk -F, '
  NR > 1 && $3 != "setup" { if (prev_state == "diminishing" && $7 == "diminishing") { n++; if ($8 + 0 <= prev + 0) { s++; at = at $2 "s " } }
                            prev_state = $7; prev = $8 }
  END { print n + 0, s + 0, (at == "" ? "-" : at) }' "$SAMPLES")
stall_text="$intervals intervals while diminishing, $stalls without a new frame"
[ "$stalls" -eq 0 ] || stall_text="$stall_text (ending at soak_s $stall_at)"
check no-stall "$stall_text" "frames_processed grows every interval" "$([ "$intervals" -gt 0 ] && [ "$stalls" -eq 0 ] && echo 1 || echo 0)"

# diminishes: the output is still diminished at the end, not only passed through.
read -r dim_first dim_last < <(values frames_diminished $((TOTAL_S - 60)) $((TOTAL_S + 3600)) |
  awk 'NR == 1 { f = $1 } { l = $1 } END { print f, l }')
if [ -n "$dim_first" ] && [ -n "$dim_last" ]; then
  check diminishes "frames diminished in the last minute: $((dim_last - dim_first))" "more than 0" "$([ "$dim_last" -gt "$dim_first" ] && echo 1 || echo 0)"
else
  check diminishes "no samples in the last minute" "more than 0" 0
fi

# exit
if [ -n "$EXIT_RC" ]; then
  check exit "exit status $EXIT_RC after ${EXIT_S} s" "0 within 60 s" "$([ "$EXIT_RC" = 0 ] && echo 1 || echo 0)"
else
  check exit "the daemon was already gone" "0 within 60 s" 0
fi

# ---- the summary ----

rows() { awk -F, -v c="$(column "$1")" 'NR > 1 && $3 == "soak" && $c != "" { print $c }' "$SAMPLES"; }
p50_first=$(values p50_ms "$WARM_S" $((WARM_S + 60)) | median)
p50_last=$(values p50_ms $((TOTAL_S - 60)) $((TOTAL_S + 3600)) | median)
tex_first=$(values texture_bytes "$WARM_S" $((WARM_S + 60)) | median)
tex_last=$(values texture_bytes $((TOTAL_S - 60)) $((TOTAL_S + 3600)) | median)
heap_first=$(values heap_in_use_kib "$WARM_S" $((WARM_S + 60)) | median)
heap_last=$(values heap_in_use_kib $((TOTAL_S - 60)) $((TOTAL_S + 3600)) | median)
rss_min=$(rows rss_kib | sort -g | head -n 1)
rss_max=$(rows rss_kib | sort -g | tail -n 1)
frames_end=$(awk -F, 'NR > 1 && $8 != "" { f = $8; d = $9 } END { print f, d }' "$SAMPLES")
# The pipeline's state in the samples taken while diminishing after the warm-up: "tracking 340,
# relocalizing 12" (what status's diminish.pipeline_state said).
pipeline_states=$(awk -F, -v warm="$WARM_S" 'NR > 1 && $2 != "" && $2 + 0 >= warm && $7 == "diminishing" && $16 != "" { n[$16]++ }
  END { for (s in n) printf "%s%s %d", (out++ ? ", " : ""), s, n[s] }' "$SAMPLES")
WALL_S=$((($(now_us) - START_US) / 1000000))
{
  echo "# diminishd soak: $MINUTES min (warm-up $WARMUP min), $(date -u +%Y-%m-%dT%H:%MZ)"
  echo
  echo "Source: ViSP cube, live looping replay of frames 56-101 (56-79 and back), $([ -n "$OCCLUDED" ] && echo "a textured box pasted into 56-79" || echo "no box (clean frames)"); output null."
  echo "Wall time $((WALL_S / 60)) min $((WALL_S % 60)) s including the setup. Samples every $SAMPLE_S s: $SAMPLES."
  echo
  echo "| check | measured | limit | result |"
  echo "|---|---|---|---|"
  for c in "${CHECKS[@]}"; do
    IFS='|' read -r name value lim verdict <<<"$c"
    echo "| $name | $value | $lim | **$verdict** |"
  done
  echo
  echo "| also seen | |"
  echo "|---|---|"
  echo "| RSS after warm-up, min / max | $(fmt "$(awk -v x="${rss_min:-0}" 'BEGIN { print x / 1024 }')") / $(fmt "$(awk -v x="${rss_max:-0}" 'BEGIN { print x / 1024 }')") MiB |"
  echo "| heap in use (status memory.heap_in_use_bytes), first / last minute median | $(fmt "$(awk -v x="${heap_first:-0}" 'BEGIN { print x / 1024 }')") / $(fmt "$(awk -v x="${heap_last:-0}" 'BEGIN { print x / 1024 }')") MiB |"
  echo "| latency p50, first / last minute median | $(fmt "$p50_first") / $(fmt "$p50_last") ms |"
  echo "| texture cache, first / last minute median | $(fmt "$(awk -v x="${tex_first:-0}" 'BEGIN { print x / 1048576 }')") / $(fmt "$(awk -v x="${tex_last:-0}" 'BEGIN { print x / 1048576 }')") MiB |"
  echo "| frames processed / dropped at the end | ${frames_end% *} / ${frames_end#* } |"
  echo "| pipeline state while diminishing, samples after the warm-up | ${pipeline_states:--} |"
  echo "| captures (failed) | ${COUNT[capture]:-0} (${COUNT[capture-failed]:-0}) |"
  echo "| models saved, loaded, deleted (failed) | ${COUNT[model-save]:-0}, ${COUNT[model-load]:-0}, ${COUNT[model-delete]:-0} ($((${COUNT[model-save-failed]:-0} + ${COUNT[model-load-failed]:-0} + ${COUNT[model-delete-failed]:-0}))) |"
  echo "| ROI changes: place, adjust, set (refused) | ${COUNT[roi-place]:-0}, ${COUNT[roi-adjust]:-0}, ${COUNT[roi-set]:-0} ($((${COUNT[roi-place-failed]:-0} + ${COUNT[roi-adjust-failed]:-0} + ${COUNT[roi-set-failed]:-0}))) |"
  echo "| diminish off/on toggles, snapshots | ${COUNT[diminish-off]:-0}, ${COUNT[snapshot]:-0} |"
  echo "| short clients, subscribe clients | ${COUNT[clients]:-0}, ${COUNT[subscribe]:-0} |"
  echo "| commands refused (exit 1), lost (exit 3) | $REFUSED, $LOST |"
  echo "| state directory at the end | $STATE_DIR_KIB KiB, $MODELS_LEFT models |"
} >"$OUT/summary.md"
cat "$OUT/summary.md"
if [ ${#FAILED[@]} -gt 0 ]; then
  echo "soak: FAILED: ${FAILED[*]}" >&2
  exit 1
fi
log "every check passed"
exit 0
