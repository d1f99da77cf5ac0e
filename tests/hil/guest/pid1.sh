#!/bin/sh
# PID 1 of the HIL guest (after the initramfs): the host's root is / (read-only), the run folder
# `hilrun` is mounted writable at its host path, and job.sh there (written by run-guest.sh) runs
# the guest script. Its exit status goes to $hilrun/rc, its output to $hilrun/guest.log.
export PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin HOME=/root TERM=dumb LANG=C.UTF-8
mount -t tmpfs tmpfs /run
# The scratch folders are tmpfs in the guest. When the source tree or the run folder lives under
# one (a clone in /tmp, say), the host's copy of its top folder is bound back over the tmpfs.
mkdir -p /run/hil-host
for d in /tmp /var/tmp /root /var/log; do
  keep=""
  for p in "$hilrun" "$hilinit"; do
    case "$p" in "$d"/*) rest=${p#"$d"/}; top=${rest%%/*}; case " $keep " in *" $top "*) ;; *) keep="$keep $top" ;; esac ;; esac
  done
  if [ -n "$keep" ]; then mkdir -p "/run/hil-host$d" && mount --bind "$d" "/run/hil-host$d"; fi
  mount -t tmpfs tmpfs "$d"
  for top in $keep; do mkdir -p "$d/$top" && mount --bind "/run/hil-host$d/$top" "$d/$top"; done
done
mkdir -p /dev/pts /dev/shm
mount -t devpts devpts /dev/pts
mount -t tmpfs tmpfs /dev/shm
mount -t debugfs none /sys/kernel/debug 2>/dev/null
mount -t configfs none /sys/kernel/config 2>/dev/null
O=trans=virtio,version=9p2000.L,msize=1048576
if ! mount -t 9p -o $O,rw hilrun "$hilrun"; then
  echo "HIL: mounting the run folder $hilrun failed"
  exec /bin/busybox poweroff -f
fi
echo "HIL: guest up at $(cut -d' ' -f1 /proc/uptime)s"
sh "$hilrun/job.sh" > "$hilrun/guest.log" 2>&1
rc=$?
echo "$rc" > "$hilrun/rc"
echo "HIL: guest script rc=$rc at $(cut -d' ' -f1 /proc/uptime)s"
sync
# Not sysrq: 9p vanished under the shell and the kernel panicked that way.
exec /bin/busybox poweroff -f
