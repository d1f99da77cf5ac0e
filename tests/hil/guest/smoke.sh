# HIL guest script: the harness itself. Every driver of the suite loads and shows its devices.
. "$HIL_SOURCE_DIR/tests/hil/guest/lib.sh"
uname -r
hil_check "vivid loads" hil_load vivid
hil_check "v4l2loopback loads" hil_load v4l2loopback
hil_check "vimc loads" hil_load vimc
hil_check "gpio-sim loads" hil_load gpio-sim
hil_check "vkms loads" hil_load vkms
hil_udev_fix
hil_check "video nodes appear" hil_wait 10 test -e /dev/video10
hil_check "a media device appears" hil_wait 10 test -e /dev/media0
hil_check "a DRM card appears" hil_wait 10 test -e /dev/dri/card0
hil_check "gpio-sim configfs is there" test -d /sys/kernel/config/gpio-sim
hil_check "udev data written for libcamera" sh -c 'ls /run/udev/data | grep -q .'
ls -l /dev/video* /dev/media* /dev/dri/ 2>&1
hil_finish
