# HIL guest script: the libcamera backend against vimc (list, capture, vimc's colour bars, buffer
# return, controls). Run by tests/hil/run-guest.sh (CTest: hil_libcamera).
. "$HIL_SOURCE_DIR/tests/hil/guest/lib.sh"
hil_load vimc || exit 1
hil_wait 10 test -e /dev/media0 || { hil_log "no /dev/media0 after loading vimc"; exit 1; }
hil_udev_fix
export LIBCAMERA_LOG_LEVELS=*:ERROR  # vimc's sensor has no entry in the properties database: warnings
hil_check "vimc: libcamera lists and captures the colour bars" "$HIL_TESTS/hil_libcamera_check"
hil_finish
