# HIL guest script: the KMS output against vkms (mode set, paced page flips, the scanout read back
# through vkms's writeback connector). Run by tests/hil/run-guest.sh (CTest: hil_kms).
. "$HIL_SOURCE_DIR/tests/hil/guest/lib.sh"
hil_load vkms || exit 1
hil_wait 10 test -e /dev/dri/card0 || { hil_log "no /dev/dri/card0 after loading vkms"; exit 1; }
ls -l /dev/dri
# Mesa draws with its software rasteriser on this KMS-only card (kms_swrast).
hil_check "vkms: mode, paced flips, writeback equals what was drawn" "$HIL_TESTS/hil_kms_check" kms:card0:Virtual-1:640x480
hil_finish
