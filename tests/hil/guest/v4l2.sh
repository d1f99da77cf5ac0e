# HIL guest script: the V4L2 capture backend, the V4L2 output and the record/replay workflow
# against real drivers (v4l2loopback, vivid). Run by tests/hil/run-guest.sh (CTest: hil_v4l2).
. "$HIL_SOURCE_DIR/tests/hil/guest/lib.sh"
CHECK=$HIL_TESTS/hil_v4l2_check
DIMINISH=$HIL_BIN/diminish
VISP=${HIL_VISP_SEQUENCE:-/usr/share/visp-images-data/ViSP-images/cube}
FRAMES=40

hil_load vivid n_devs=1 node_types=0x101 || exit 1
hil_load v4l2loopback || exit 1
v4l2-ctl --list-devices 2>&1 | head -12

# (a) A real sequence (ViSP cube, 384x288 grey) into v4l2loopback with the project's tool, back
# through the V4L2 backend with `diminish record`, compared frame by frame with the source.
loopback_roundtrip() {
  _fmt=$1; _min_db=$2; _dev=$3; _dir=/tmp/rec-$_fmt
  mkdir -p /tmp/src-$_fmt
  i=0; for f in "$VISP"/image.00[0-3]*.pgm; do [ $i -lt $FRAMES ] && ln -sf "$f" /tmp/src-$_fmt/; i=$((i+1)); done
  # exclusive_caps=1: the capture side appears once the writer streams; record waits for it
  # (its reopen loop), and stops on SIGINT once the feeder is done.
  "$DIMINISH" record v4l2:$_dev "$_dir" --duration 120 --wait-camera 60 2>/tmp/record-$_fmt.err &
  _recorder=$!
  # Start feeding once the recorder is up and waiting (programs start slowly under TCG).
  hil_wait 60 grep -q "waiting" /tmp/record-$_fmt.err || { hil_log "the recorder did not start"; cat /tmp/record-$_fmt.err; return 1; }
  "$DIMINISH" replay-to-v4l2 /tmp/src-$_fmt $_dev --fps 10 --pixel-format "$_fmt"
  _frc=$?
  sleep 2
  kill -TERM $_recorder
  wait $_recorder; _rc=$?
  cat /tmp/record-$_fmt.err
  [ $_rc -eq 0 ] && [ $_frc -eq 0 ] || { hil_log "record rc=$_rc, replay-to-v4l2 rc=$_frc"; return 1; }
  head -3 "$_dir/rgb.txt"; cat "$_dir/recording.json" | tr -d '\n' | head -c 400; echo
  "$CHECK" psnr "$_dir" /tmp/src-$_fmt "$_min_db" 10
}
# Grey (GREY: bit exact) and YUYV (luma through BT.601 limited range: a quantisation of ~0.5 level).
hil_check "loopback GREY: recorded frames equal the ViSP source" loopback_roundtrip GREY 60 /dev/video10
hil_check "loopback YUYV: recorded frames match the ViSP source" loopback_roundtrip YUYV 38 /dev/video11
# A recording is a replay source: diminish replay reads it back with its recorded times.
hil_check "a recording replays" sh -c "'$DIMINISH' replay /tmp/rec-YUYV --fast | grep -E 'frames|kind|tum'"

# (b) vivid: every format it offers is negotiated and converted (the 75% colour bars), sizes and
# rates are selected, controls lock and unlock, and an unbind mid-stream gives no-camera until
# the device is bound again.
# vivid writes status text over the top of its pattern: off (osd_text_mode=2: none).
v4l2-ctl -d /dev/video0 -c osd_text_mode=2 || hil_log "cannot turn vivid's text off"
hil_check "vivid: formats negotiated and converted" "$CHECK" formats /dev/video0
hil_check "vivid: size and frame-rate selection" "$CHECK" select /dev/video0
hil_check "vivid: camera controls" "$CHECK" controls /dev/video0
hil_check "vivid: unplug and reopen by card name" "$CHECK" unplug card=vivid /sys/bus/platform/drivers/vivid vivid.0
hil_finish
