#!/bin/sh
# Runs GUEST_SCRIPT [ARGS...] inside QEMU on Debian's own kernel with real drivers (vivid,
# v4l2loopback, vimc, gpio-sim, vkms) and returns its exit status. See docs/hil.md.
#
#   tests/hil/run-guest.sh tests/hil/guest/v4l2.sh
#
# The guest sees the host's root read-only (same paths: the build tree and its binaries are where
# they are here), a writable run folder $HIL_OUT, tmpfs on /tmp, /run, /root. The guest script
# sources tests/hil/guest/lib.sh for helpers (hil_load vivid, hil_udev_fix, hil_check ...).
# Exit 77 (skip) only when QEMU itself cannot run; a missing kernel module, a build failure or a
# failing guest script fail.
#
# Environment: HIL_BUILD_DIR (default: ./build) the CMake build tree; HIL_DIR (default
# $HIL_BUILD_DIR/hil) the cache of the prepared kernel and the run folders; HIL_TIMEOUT (seconds,
# default 900) for the whole boot; HIL_SMP (2), HIL_MEM (MiB, 1536); HIL_ACCEL (tcg; kvm where it
# works); HIL_KEEP=1 keeps the run folder.
set -eu
HERE=$(cd "$(dirname "$0")" && pwd)
SRC=$(cd "$HERE/../.." && pwd)
[ $# -ge 1 ] || { echo "usage: $0 GUEST_SCRIPT [ARGS...]" >&2; exit 2; }
SCRIPT=$(realpath "$1")
shift
[ -f "$SCRIPT" ] || { echo "hil: $SCRIPT: no such guest script" >&2; exit 2; }
BUILD=$(realpath "${HIL_BUILD_DIR:-$PWD/build}")
HIL=${HIL_DIR:-$BUILD/hil}

if ! command -v qemu-system-x86_64 >/dev/null 2>&1 || ! qemu-system-x86_64 --version >/dev/null 2>&1; then
  echo "hil: SKIP: qemu-system-x86_64 cannot run here (apt-get install qemu-system-x86)"
  exit 77
fi

K=$(sh "$HERE/prepare.sh" "$HIL" | tail -n 1)
KV=$(cat "$K/ready")

# The guest sees this machine's root read-only and mounts the modules over its /lib/modules,
# which a container without a kernel of its own may lack: an empty mount point is all it needs.
[ -d /lib/modules ] || mkdir -p /lib/modules || { echo "hil: /lib/modules is missing and cannot be made (the guest mounts its modules there)" >&2; exit 2; }

NAME=$(basename "$SCRIPT" .sh)
mkdir -p "$HIL/runs"
RUN=$(mktemp -d "$HIL/runs/$NAME.XXXXXX")
case "$RUN$SRC$BUILD" in *" "*) echo "hil: paths with spaces are not supported: $RUN" >&2; exit 2 ;; esac
quote() { printf "'%s'" "$(printf '%s' "$1" | sed "s/'/'\\\\''/g")"; }
{
  echo "export HIL_OUT=$RUN HIL_SOURCE_DIR=$SRC HIL_BUILD_DIR=$BUILD HIL_KERNEL=$KV"
  echo "cd $(quote "$PWD")"
  printf 'exec sh %s' "$(quote "$SCRIPT")"
  for a in "$@"; do printf ' %s' "$(quote "$a")"; done
  echo
} > "$RUN/job.sh"

# TCG by default: a /dev/kvm inside a VM may exist and still hang (nested virtualisation);
# HIL_ACCEL=kvm where it is known to work.
ACCEL=${HIL_ACCEL:-tcg,thread=multi}
START=$(date +%s)
set +e
timeout "${HIL_TIMEOUT:-900}" qemu-system-x86_64 -nodefaults -no-user-config -display none -no-reboot \
  -serial "file:$RUN/console.log" -accel "$ACCEL" -smp "${HIL_SMP:-2}" -m "${HIL_MEM:-1536}" \
  -kernel "$K/kroot/boot/vmlinuz-$KV" -initrd "$K/initrd.cpio.gz" \
  -append "console=ttyS0 quiet loglevel=4 panic=-1 hilinit=$SRC/tests/hil/guest/pid1.sh hilrun=$RUN" \
  -virtfs local,path=/,mount_tag=hostroot,security_model=none,readonly=on,multidevs=remap \
  -virtfs "local,path=$K/kroot/lib/modules,mount_tag=mods,security_model=none,readonly=on" \
  -virtfs "local,path=$RUN,mount_tag=hilrun,security_model=none" \
  >"$RUN/qemu.log" 2>&1
QRC=$?
set -e
echo "hil: $NAME: QEMU exited $QRC after $(( $(date +%s) - START )) s (run folder $RUN)"
[ -f "$RUN/guest.log" ] && sed 's/^/guest| /' "$RUN/guest.log"
if [ -f "$RUN/rc" ]; then
  RC=$(cat "$RUN/rc")
else
  if [ "$QRC" -ne 0 ] && [ "$QRC" -ne 124 ] && ! grep -q "HIL: initramfs up" "$RUN/console.log" 2>/dev/null; then
    echo "hil: SKIP: QEMU could not run:"; cat "$RUN/qemu.log"
    exit 77
  fi
  [ "$QRC" -eq 124 ] && echo "hil: $NAME: timed out after ${HIL_TIMEOUT:-900} s"
  echo "hil: $NAME: the guest script did not finish; console:"
  tail -n 40 "$RUN/console.log" 2>/dev/null || true
  RC=1
fi
[ "$RC" -ne 0 ] && { echo "hil: console tail:"; tail -n 20 "$RUN/console.log" 2>/dev/null || true; }
[ "$RC" -eq 0 ] && [ -z "${HIL_KEEP:-}" ] && rm -rf "$RUN"
exit "$RC"
