# Helpers for HIL guest scripts (tests/hil/guest/*.sh): `. "$HIL_SOURCE_DIR/tests/hil/guest/lib.sh"`.
# Set by run-guest.sh: HIL_OUT (writable, kept on failure), HIL_SOURCE_DIR, HIL_BUILD_DIR, HIL_KERNEL.
HIL_BIN=$HIL_BUILD_DIR/bin
HIL_TESTS=$HIL_BUILD_DIR/tests
HIL_FAILED=0

hil_now() { cut -d' ' -f1 /proc/uptime; }
hil_log() { echo "[$(hil_now)] $*"; }
# hil_check NAME CMD...: runs CMD, reports PASS/FAIL, and remembers a failure for hil_finish.
hil_check() {
  _name=$1; shift
  _t0=$(hil_now)
  if "$@"; then hil_log "PASS $_name ($(echo "$(hil_now) $_t0" | awk '{printf "%.1f", $1-$2}') s)"
  else hil_log "FAIL $_name (rc=$?)"; HIL_FAILED=1; fi
}
# hil_finish: the script's exit status (call last: `hil_finish`).
hil_finish() {
  dmesg | grep -E 'BUG:|Oops|WARNING:|Call Trace' | head -5
  [ "$HIL_FAILED" -eq 0 ] && hil_log "all checks passed" || hil_log "some checks failed"
  exit "$HIL_FAILED"
}
# hil_wait SECONDS CMD...: polls CMD every 0.1 s until it succeeds; false on timeout.
hil_wait() {
  _left=$(( $1 * 10 )); shift
  until "$@" >/dev/null 2>&1; do
    _left=$((_left - 1)); [ "$_left" -gt 0 ] || return 1
    sleep 0.1
  done
}

# hil_load DRIVER [MODULE ARGS]: loads one of the HIL drivers with defaults suited to the tests.
#   vivid          one capture + one output node (/dev/video0, /dev/video1), webcam input
#   v4l2loopback   /dev/video10 and /dev/video11 (cards "hil-loopback", "hil-loopback-2"), exclusive_caps=1:
#                  once written to, a device stays a capture device; use a fresh one per writer
#   vimc           the virtual media controller camera (run hil_udev_fix before libcamera)
#   gpio-sim       the module only; configure banks through configfs (/sys/kernel/config/gpio-sim)
#   vkms           /dev/dri/card0 with a Virtual-1 connector (and writeback)
hil_load() {
  _drv=$1; shift
  case $_drv in
    vivid) [ $# -gt 0 ] || set -- n_devs=1 node_types=0x101 ;;
    v4l2loopback) [ $# -gt 0 ] || set -- devices=2 video_nr=10,11 card_label=hil-loopback,hil-loopback-2 exclusive_caps=1,1 max_buffers=4 ;;
    vkms) [ $# -gt 0 ] || set -- enable_writeback=1 ;;
  esac
  modprobe "$_drv" "$@" || { hil_log "modprobe $_drv $* failed"; return 1; }
  [ "$_drv" = gpio-sim ] && { mountpoint -q /sys/kernel/config || mount -t configfs none /sys/kernel/config; }
  return 0
}
# hil_load_all: every driver the suite knows, with the defaults above.
hil_load_all() { for d in vivid v4l2loopback vimc gpio-sim vkms; do hil_load $d || return 1; done; hil_udev_fix; }

# libcamera lists only devices udev has initialised; the guest runs no udevd, so mark each media
# and video4linux device initialised in udev's database.
hil_udev_fix() {
  mkdir -p /run/udev/data
  for d in /sys/bus/media/devices/* /sys/class/video4linux/*; do
    [ -e "$d/dev" ] && echo "I:1" > "/run/udev/data/c$(cat "$d/dev")"
  done
  return 0
}
