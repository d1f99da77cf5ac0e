#!/bin/sh
# Prepares what tests/hil/run-guest.sh boots, once, under a cache folder (default build/hil):
# Debian's own kernel (the ABI that linux-image-amd64 depends on now), its headers, the drivers
# Debian's kernel lacks built as modules (v4l2loopback from v4l2loopback-source; vimc, vkms,
# gpio-sim and gpio-mockup with irq_sim from linux-source), and a busybox initramfs. Nothing is
# installed: packages are fetched with `apt-get download` and unpacked with `dpkg -x`; /boot is
# never touched. Prints the prepared folder ($HIL/<kernel ABI>) on its last line.
#
# usage: prepare.sh [CACHE_DIR]     (env: HIL_KERNEL_ABI=6.1.0-NN-amd64 pins the ABI)
set -eu

HERE=$(cd "$(dirname "$0")" && pwd)
HIL=${1:-${HIL_DIR:-$PWD/build/hil}}
mkdir -p "$HIL"
HIL=$(cd "$HIL" && pwd)
log() { echo "hil-prepare: $*" >&2; }
die() { echo "hil-prepare: error: $*" >&2; exit 1; }

for tool in apt-get apt-cache dpkg make gcc-12 modprobe depmod cpio gzip flock; do
  command -v $tool >/dev/null 2>&1 || die "$tool is missing (tools/setup-debian.sh installs what the HIL suite needs)"
done
[ -x /bin/busybox ] && busybox --list 2>/dev/null | grep -qx switch_root || die "/bin/busybox is missing (busybox-static)"
ldd /bin/busybox >/dev/null 2>&1 && die "/bin/busybox is dynamically linked: install busybox-static"
[ -f /usr/src/v4l2loopback.tar.bz2 ] || die "/usr/src/v4l2loopback.tar.bz2 is missing (v4l2loopback-source)"

# The kernel ABI moves as Debian updates: ask the metapackage which one is current.
KV=${HIL_KERNEL_ABI:-$(apt-cache depends linux-image-amd64 2>/dev/null |
  awk '/Depends: linux-image-[0-9]/ { sub("linux-image-", "", $2); print $2; exit }')}
[ -n "$KV" ] || die "cannot resolve the kernel ABI from linux-image-amd64 (apt-get update?)"
ABI=${KV%-amd64}                       # 6.1.0-58
SERIES=$(echo "$KV" | cut -d. -f1-2)   # 6.1
K=$HIL/$KV
mkdir -p "$K"

# One preparation at a time (parallel CTest runs share the cache).
exec 9>"$K/.lock"
flock 9
if [ -f "$K/ready" ]; then echo "$K"; exit 0; fi
log "preparing kernel $KV in $K (once; later runs reuse it)"
cd "$K"

# --- packages -------------------------------------------------------------------------------
mkdir -p debs
PKGS="linux-image-$KV linux-headers-$KV linux-headers-$ABI-common linux-kbuild-$SERIES linux-source-$SERIES"
(cd debs && for p in $PKGS; do ls ${p}_*.deb >/dev/null 2>&1 || apt-get download -q "$p" 2>&1 | grep -v '^W: Download is performed unsandboxed' || true; done)
for p in $PKGS; do ls debs/${p}_*.deb >/dev/null 2>&1 || die "apt-get download $p failed"; done
IMAGE_VERSION=$(dpkg-deb -f debs/linux-image-${KV}_*.deb Version)
SOURCE_VERSION=$(dpkg-deb -f debs/linux-source-${SERIES}_*.deb Version)
[ "$IMAGE_VERSION" = "$SOURCE_VERSION" ] ||
  log "warning: linux-source $SOURCE_VERSION differs from the kernel's $IMAGE_VERSION; modules are built from it anyway"

rm -rf kroot hdr src build
dpkg -x debs/linux-image-${KV}_*.deb kroot
for p in linux-headers-$KV linux-headers-$ABI-common linux-kbuild-$SERIES; do dpkg -x debs/${p}_*.deb hdr; done
KH=$K/hdr/usr/src/linux-headers-$KV
# The headers' Makefile includes the common part by its installed path: point it here.
sed -i "s|include /usr/src/|include $K/hdr/usr/src/|" "$KH/Makefile"

# --- modules Debian's kernel does not build -------------------------------------------------
# Only the folders needed from linux-source (the whole tree unpacks to ~1.3 GB).
log "unpacking drivers from linux-source-$SERIES"
mkdir -p src
S=linux-source-$SERIES
dpkg-deb --fsys-tarfile debs/linux-source-${SERIES}_*.deb | tar -x -C src --wildcards "./usr/src/$S.tar.xz"
tar -C src -xf src/usr/src/$S.tar.xz $S/drivers/gpio/gpio-sim.c $S/drivers/gpio/gpio-mockup.c \
  $S/drivers/gpio/gpiolib.h $S/kernel/irq/irq_sim.c $S/drivers/media/test-drivers/vimc $S/drivers/gpu/drm/vkms
rm -rf src/usr
L=src/$S
mkdir -p build/gpio
cp $L/drivers/gpio/gpio-sim.c $L/drivers/gpio/gpio-mockup.c $L/drivers/gpio/gpiolib.h $L/kernel/irq/irq_sim.c build/gpio/
cp -r $L/drivers/media/test-drivers/vimc $L/drivers/gpu/drm/vkms build/
# CONFIG_IRQ_SIM is off in Debian, so gpio-sim's interrupt simulator is built as its own module;
# irq_to_desc() is not exported to modules, generic_handle_irq() does the same job.
sed -i 's/handle_simple_irq(irq_to_desc(irqnum));/generic_handle_irq(irqnum);/' build/gpio/irq_sim.c
grep -q 'generic_handle_irq(irqnum)' build/gpio/irq_sim.c || die "irq_sim.c changed upstream: the patch no longer applies"
echo 'MODULE_LICENSE("GPL");' >> build/gpio/irq_sim.c
echo 'obj-m := irq_sim.o gpio-sim.o gpio-mockup.o' > build/gpio/Kbuild
tar -C build -xjf /usr/src/v4l2loopback.tar.bz2   # -> build/modules/v4l2loopback

JOBS=$(nproc 2>/dev/null || echo 2)
build() { log "building $1"; make -s -j"$JOBS" -C "$KH" M="$K/build/$1" $2 modules >"$K/build/$(basename $1).log" 2>&1 ||
  { tail -30 "$K/build/$(basename $1).log" >&2; die "building $1 failed (log: $K/build/$(basename $1).log)"; }; }
build gpio ""
build vimc CONFIG_VIDEO_VIMC=m
build vkms CONFIG_DRM_VKMS=m
build modules/v4l2loopback ""

M=kroot/lib/modules/$KV
mkdir -p $M/updates
cp build/gpio/*.ko build/vimc/vimc.ko build/vkms/vkms.ko build/modules/v4l2loopback/v4l2loopback.ko $M/updates/
depmod -b "$K/kroot" "$KV"

# --- initramfs: busybox, the virtio + 9p modules; /init mounts the host root ----------------
rm -rf initrd
mkdir -p initrd/bin initrd/m initrd/proc initrd/sys initrd/dev initrd/newroot
cp /bin/busybox initrd/bin/busybox
modprobe -a -d "$K/kroot" -S "$KV" --show-depends virtio_pci 9pnet_virtio 9p |
  awk '$1 == "insmod" { print $2 }' | awk '!seen[$0]++' > initrd/m/order.full
: > initrd/m/order
while read -r ko; do cp "$ko" initrd/m/; basename "$ko" >> initrd/m/order; done < initrd/m/order.full
rm initrd/m/order.full
cp "$HERE/initramfs-init.sh" initrd/init
chmod +x initrd/init
(cd initrd && find . | cpio -o -H newc --quiet | gzip -1) > initrd.cpio.gz
rm -rf initrd src build/vimc/*.o build/vkms/*.o

echo "$KV" > ready
log "ready: $K"
echo "$K"
