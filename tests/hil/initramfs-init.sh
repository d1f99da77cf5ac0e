#!/bin/busybox sh
# /init of the HIL initramfs (tests/hil/prepare.sh packs it): loads virtio + 9p, mounts the
# host's root read-only and the prepared kernel's modules, then hands over to the guest's PID 1
# (tests/hil/guest/pid1.sh in the source tree, named by `hilinit=` on the kernel command line).
/bin/busybox --install -s /bin
mount -t proc proc /proc
mount -t sysfs sys /sys
mount -t devtmpfs dev /dev
echo "HIL: initramfs up at $(cut -d' ' -f1 /proc/uptime)s"
while read -r ko; do insmod "/m/$ko" || echo "HIL: insmod $ko failed"; done < /m/order
O=trans=virtio,version=9p2000.L,msize=1048576
fail() { echo "HIL: $*"; poweroff -f; sleep 5; }
mount -t 9p -o $O,ro,cache=loose hostroot /newroot || fail "mounting the host root over 9p failed"
mount -t 9p -o $O,ro mods /newroot/lib/modules || fail "mounting the modules over 9p failed"
[ -n "$hilinit" ] && [ -f "/newroot$hilinit" ] || fail "no guest init '$hilinit' in the host root"
mount --move /proc /newroot/proc
mount --move /sys /newroot/sys
mount --move /dev /newroot/dev
exec switch_root /newroot /bin/sh "$hilinit"
