#!/bin/bash
# Boots a throw-away systemd as PID 1 of new pid/mount/net/uts/ipc namespaces, on an overlay
# of this machine's / whose writes go to a tmpfs, with a private /dev. Used by install_test.sh
# (step systemd) to run the installed package under a real service manager on a machine (or CI
# container) whose own PID 1 is not systemd. Nothing it does outlives it; it needs root.
#   boot_systemd.sh OVERLAY_DIR SHARED_DIR   (SHARED_DIR is bind-mounted at the same path inside)
set -euo pipefail
base="$1" shared="$2"

if [ "${BOOT_SYSTEMD_STAGE:-outer}" = outer ]; then
  # Own cgroups below the current ones: the inner systemd takes its cgroup as its root, so its
  # units are a subtree of ours (remove_cgroups in install_test.sh deletes them afterwards).
  for hierarchy in /sys/fs/cgroup/*/ /sys/fs/cgroup/; do
    [ -f "$hierarchy/cgroup.procs" ] || continue
    mkdir -p "$hierarchy/diminish-install-test"
    echo $$ > "$hierarchy/diminish-install-test/cgroup.procs" 2>/dev/null || true
  done
  BOOT_SYSTEMD_STAGE=inner exec unshare --pid --fork --mount --net --uts --ipc "$0" "$@"
fi

mount --make-rprivate /
mkdir -p "$base/t" "$base/root"
mount -t tmpfs tmpfs "$base/t"
mkdir -p "$base/t/up" "$base/t/work"
mount -t overlay overlay -o "lowerdir=/,upperdir=$base/t/up,workdir=$base/t/work" "$base/root"
root="$base/root"
mount -t proc proc "$root/proc"
mount --rbind /sys "$root/sys"
mount -t tmpfs -o mode=0755 tmpfs "$root/run"
mount -t tmpfs -o mode=1777 tmpfs "$root/tmp"
# A private /dev with the pseudo devices only, as systemd-nspawn makes.
mount -t tmpfs -o mode=0755 tmpfs "$root/dev"
for node in null:1:3 zero:1:5 full:1:7 random:1:8 urandom:1:9 tty:5:0; do
  IFS=: read -r name major minor <<<"$node"
  mknod -m 0666 "$root/dev/$name" c "$major" "$minor"
done
mkdir -p "$root/dev/pts" "$root/dev/shm"
mount -t devpts -o newinstance,ptmxmode=0666 devpts "$root/dev/pts"
ln -s pts/ptmx "$root/dev/ptmx"
mkdir -p "$root$shared" && mount --bind "$shared" "$root$shared"
# Only what the test starts: nothing of this machine's services, nothing that changes the kernel.
for unit in postgresql.service getty@.service console-getty.service systemd-timesyncd.service \
    e2scrub_reap.service systemd-pstore.service systemd-sysctl.service systemd-modules-load.service \
    systemd-binfmt.service systemd-random-seed.service apt-daily.timer apt-daily-upgrade.timer \
    dpkg-db-backup.timer e2scrub_all.timer fstrim.timer man-db.timer cron.service; do
  ln -sf /dev/null "$root/etc/systemd/system/$unit"
done
rm -f "$root/etc/machine-id"; : > "$root/etc/machine-id"  # a fresh one for this boot
export container=diminish-install-test
exec chroot "$root" /lib/systemd/systemd --unit=multi-user.target --log-target=journal --show-status=0
