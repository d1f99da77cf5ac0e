# HIL guest script: the gpiod button backend against gpio-sim (simulated presses by toggling the
# line's pull, the LED read back from the simulated value). Run by tests/hil/run-guest.sh (CTest: hil_gpio).
. "$HIL_SOURCE_DIR/tests/hil/guest/lib.sh"
hil_load gpio-sim || exit 1
C=/sys/kernel/config/gpio-sim/hil
mkdir -p $C/bank0/line0 || exit 1
echo 8 > $C/bank0/num_lines
echo button > $C/bank0/line0/name
echo 1 > $C/live || exit 1
CHIP=$(cat $C/bank0/chip_name)
SIM=/sys/devices/platform/$(cat $C/dev_name)/$CHIP
gpioinfo "$CHIP" | head -5
hil_check "gpio-sim: short, long and bouncing presses through the fd; LED driven" "$HIL_TESTS/hil_gpio_check" "$CHIP" "$SIM"
hil_finish
