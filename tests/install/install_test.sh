#!/usr/bin/env bash
# shellcheck disable=SC2015  # "check && ok || fail": ok never fails
# Install and package checks, one step per CTest test (tests/install/CMakeLists.txt, docs/install.md).
#   install_test.sh STEP --build=DIR --source=DIR --work=DIR --has-diminishd=0|1 --has-diminishctl=0|1
# STEP: layout | deb | daemon | systemd | purge | dpkg. Exit 0 pass, 1 fail, 77 skipped (something missing).
set -euo pipefail

step="$1"
shift
build="" source="" work="" has_diminishd=0 has_diminishctl=0
for arg in "$@"; do
  case "$arg" in
    --build=*) build="${arg#*=}" ;;
    --source=*) source="${arg#*=}" ;;
    --work=*) work="${arg#*=}" ;;
    --has-diminishd=*) has_diminishd="${arg#*=}" ;;
    --has-diminishctl=*) has_diminishctl="${arg#*=}" ;;
    *) echo "install_test: unknown argument $arg" >&2; exit 2 ;;
  esac
done
[ -n "$build" ] && [ -n "$source" ] && [ -n "$work" ] || { echo "install_test: --build, --source, --work needed" >&2; exit 2; }

# Highest `systemd-analyze security` exposure (0.0 best .. 10.0 worst) the unit may have. Measured
# 1.4 with systemd 252 since the setup page's loopback port (0.7 before; docs/install.md); dropping
# one more of the big protections crosses this.
exposure_threshold=1.5

failures=0
fail() { echo "FAIL: $*"; failures=$((failures + 1)); }
ok() { echo "ok: $*"; }
skip() { echo "SKIP: $*"; exit 77; }
need() { command -v "$1" >/dev/null 2>&1 || skip "$1 is not installed (tools/setup-debian.sh installs it)"; }
finish() {
  if [ "$failures" -ne 0 ]; then echo "install.$step: $failures check(s) failed"; exit 1; fi
  echo "install.$step: all checks passed"
  exit 0
}

programs=(diminish)
[ "$has_diminishd" = 1 ] && programs+=(diminishd)
[ "$has_diminishctl" = 1 ] && programs+=(diminishctl)
unit_files=(diminishd.service diminishd.socket)

# The files every install has, relative to the root, for prefix /usr (what the package uses).
expected_files() {
  for p in "${programs[@]}"; do echo "usr/bin/$p"; done
  echo etc/diminish/diminish.toml
  for u in "${unit_files[@]}"; do echo "usr/lib/systemd/system/$u"; done
  echo usr/lib/sysusers.d/diminish.conf
  echo usr/lib/udev/rules.d/60-diminish.rules
  echo usr/share/doc/diminish/README.md
  echo usr/share/doc/diminish/install.md
}

# The value of KEY= in a unit file (last one wins, as in systemd).
unit_value() { sed -n "s/^$2=//p" "$1" | tail -n 1; }
# A string value in one [section] of a TOML file: toml_value FILE SECTION KEY.
toml_value() {
  awk -v section="[$2]" -v key="$3" '
    /^\[/ { in_section = ($0 == section) }
    in_section && $1 == key && $2 == "=" { sub(/^[^=]*= */, ""); gsub(/"/, ""); print; exit }' "$1"
}

check_layout() {  # ROOT: every expected file is there
  local root="$1" f
  while read -r f; do
    if [ -e "$root/$f" ]; then ok "installed /$f"; else fail "missing /$f"; fi
  done < <(expected_files)
  for p in "${programs[@]}"; do
    [ -x "$root/usr/bin/$p" ] || fail "/usr/bin/$p is not executable"
  done
  local unit="$root/usr/lib/systemd/system/diminishd.service" exec_start config
  [ -f "$unit" ] || return 0
  exec_start="$(unit_value "$unit" ExecStart)"
  [ "${exec_start%% *}" = /usr/bin/diminishd ] && ok "ExecStart=$exec_start" || fail "ExecStart is '$exec_start', not /usr/bin/diminishd"
  config="$(sed -n 's/.*--config \([^ ]*\).*/\1/p' <<<"$exec_start")"
  [ "$config" = /etc/diminish/diminish.toml ] && [ -f "$root$config" ] && ok "ExecStart names the installed config $config" \
    || fail "ExecStart's --config '$config' is not the installed /etc/diminish/diminish.toml"
  if grep -q '^MemoryDenyWriteExecute=yes' "$unit"; then fail "MemoryDenyWriteExecute=yes breaks Mesa's llvmpipe"; fi
  # The unit's directories and the installed config agree.
  local state_dir socket listen
  state_dir="$(toml_value "$root/etc/diminish/diminish.toml" store state_dir)"
  [ "$state_dir" = "/var/lib/$(unit_value "$unit" StateDirectory)" ] && ok "store.state_dir=$state_dir is the StateDirectory" \
    || fail "store.state_dir '$state_dir' is not StateDirectory=/var/lib/$(unit_value "$unit" StateDirectory)"
  socket="$(toml_value "$root/etc/diminish/diminish.toml" daemon socket)"
  listen="$(unit_value "$root/usr/lib/systemd/system/diminishd.socket" ListenStream)"
  if [ -z "$socket" ]; then
    echo "NOTE: the installed config has no daemon.socket yet; ListenStream=$listen not compared"
  elif [ "$socket" = "$listen" ] && [ "$(dirname "$socket")" = "/run/$(unit_value "$unit" RuntimeDirectory)" ]; then
    ok "daemon.socket=$socket is the socket unit's ListenStream, inside the RuntimeDirectory"
  else
    fail "daemon.socket '$socket' differs from ListenStream '$listen' or is outside /run/$(unit_value "$unit" RuntimeDirectory)"
  fi
}

# systemd-analyze verify + security on the units installed under ROOT. verify needs ExecStart to
# exist, so it checks a copy whose absolute paths point into ROOT.
check_units() {
  local root="$1" check="$work/units-verified"
  rm -rf "$check" && mkdir -p "$check"
  for u in "${unit_files[@]}"; do
    sed -e "s|/usr/bin/|$root/usr/bin/|g" -e "s|/etc/diminish/|$root/etc/diminish/|g" \
      "$root/usr/lib/systemd/system/$u" > "$check/$u"
  done
  if [ "$has_diminishd" != 1 ]; then
    # No daemon in this build yet: verify everything else against an installed executable.
    sed -i "s|$root/usr/bin/diminishd|$root/usr/bin/diminish|" "$check/diminishd.service"
    echo "NOTE: no diminishd in this build; verify runs with ExecStart=/usr/bin/diminish in its place"
  fi
  local log="$work/verify.log" rc=0
  (cd "$check" && systemd-analyze verify --man=no "$check/diminishd.service" "$check/diminishd.socket") > "$log" 2>&1 || rc=$?
  if [ "$rc" -eq 0 ] && ! grep -q . "$log"; then
    ok "systemd-analyze verify diminishd.service diminishd.socket: no diagnostics"
  else
    sed 's/^/  verify: /' "$log"
    fail "systemd-analyze verify: exit $rc or diagnostics above"
  fi

  echo "--- systemd-analyze security --offline=yes diminishd.service (systemd $(systemctl --version | sed -n '1s/systemd \([0-9]*\).*/\1/p'))"
  local table="$work/security.txt"
  rc=0
  SYSTEMD_COLORS=0 systemd-analyze security --no-pager --offline=yes "$check/diminishd.service" > "$table" 2>&1 || rc=$?
  cat "$table"
  local exposure
  exposure="$(sed -n 's/.*Overall exposure level for diminishd.service: \([0-9.]*\).*/\1/p' "$table")"
  if [ -z "$exposure" ]; then
    fail "systemd-analyze security printed no exposure (exit $rc)"
  elif awk -v e="$exposure" -v t="$exposure_threshold" 'BEGIN { exit !(e <= t) }'; then
    ok "exposure $exposure <= $exposure_threshold"
  else
    fail "exposure $exposure above the threshold $exposure_threshold"
  fi
  echo "diminishd.service systemd-analyze security exposure: $exposure (threshold $exposure_threshold)"
}

# SIGTERM, then up to 30 s (the unit's TimeoutStopSec=) for the exit; one still there is killed. Sets stopped to the exit
# status, or "hung". (Not in $(...): only this shell can wait for its children.)
stopped=""
stop_process() {
  local pid="$1"
  kill -TERM "$pid" 2>/dev/null || true
  for _ in $(seq 1 300); do
    [ "$(ps -o stat= -p "$pid" 2>/dev/null | cut -c1)" = Z ] && break  # exited, not yet reaped
    kill -0 "$pid" 2>/dev/null || break
    sleep 0.1
  done
  # One look at the state: between a `kill -0` and a `ps` the shell may reap the exited child, and
  # an empty state then read as "still running" (a clean exit reported as hung).
  local proc_state
  proc_state="$(ps -o stat= -p "$pid" 2>/dev/null | cut -c1 || true)"
  if [ -n "$proc_state" ] && [ "$proc_state" != Z ]; then
    kill -KILL "$pid" 2>/dev/null || true
    wait "$pid" 2>/dev/null || true
    stopped="hung"
    return
  fi
  stopped=0
  wait "$pid" 2>/dev/null || stopped=$?
}

deb_file() { ls "$work"/pkg/diminish_*.deb 2>/dev/null | head -n 1; }
scratch="$work/dpkg-root"

dpkg_scratch() { dpkg --root="$scratch" --force-script-chrootless --log=/dev/null "$@"; }

case "$step" in
  layout)
    rm -f "$work/security.txt"  # tools/test.sh prints it: never a stale one
    need systemd-analyze
    root="$work/destdir"
    rm -rf "$root" && mkdir -p "$work"
    DESTDIR="$root" cmake --install "$build" --prefix /usr > "$work/install.log" 2>&1 \
      || { cat "$work/install.log"; fail "cmake --install"; finish; }
    ok "DESTDIR=$root cmake --install $build --prefix /usr ($(wc -l < "$work/install.log") lines)"
    check_layout "$root"
    check_units "$root"
    # The default prefix: binaries and units under /usr/local, the config in /usr/local/etc.
    local_root="$work/destdir-local"
    rm -rf "$local_root"
    DESTDIR="$local_root" cmake --install "$build" --prefix /usr/local > /dev/null 2>&1 || fail "cmake --install --prefix /usr/local"
    grep -qx "ExecStart=/usr/local/bin/diminishd --config /usr/local/etc/diminish/diminish.toml" \
      "$local_root/usr/local/lib/systemd/system/diminishd.service" && [ -f "$local_root/usr/local/etc/diminish/diminish.toml" ] \
      && ok "prefix /usr/local: unit and config follow the prefix" || fail "prefix /usr/local: unit paths do not follow the prefix"
    finish
    ;;

  deb)
    need dpkg-deb
    need dpkg-shlibdeps
    need file
    rm -rf "$work/pkg" "$scratch" && mkdir -p "$work/pkg"
    (cd "$work/pkg" && cpack -G DEB --config "$build/CPackConfig.cmake" -B "$work/pkg") > "$work/cpack.log" 2>&1 \
      || { cat "$work/cpack.log"; fail "cpack -G DEB"; finish; }
    deb="$(deb_file)"
    [ -n "$deb" ] || { cat "$work/cpack.log"; fail "cpack made no diminish_*.deb"; finish; }
    ok "cpack -G DEB: $(basename "$deb") ($(du -h "$deb" | cut -f1))"
    echo "--- dpkg-deb -I $(basename "$deb")"
    dpkg-deb -I "$deb" | tee "$work/deb-info.txt"
    depends="$(dpkg-deb -f "$deb" Depends)"
    for dep in libopencv-core libsqlite3 libstdc++6 libc6 libegl-mesa0 libgl1-mesa-dri; do
      grep -q "$dep" <<<"$depends" && ok "Depends has $dep" || fail "Depends lacks $dep (shlibdeps or CPACK_DEBIAN_PACKAGE_DEPENDS)"
    done
    [ "$(dpkg-deb -f "$deb" Package)" = diminish ] || fail "package name is not diminish"
    dpkg-deb --ctrl-tarfile "$deb" | tar -tf - > "$work/deb-control.txt"
    for s in postinst prerm postrm conffiles; do
      grep -qx "./$s" "$work/deb-control.txt" && ok "control has $s" || fail "control lacks $s"
    done
    conffiles="$(dpkg-deb --ctrl-tarfile "$deb" | tar -xOf - ./conffiles)"
    [ "$conffiles" = /etc/diminish/diminish.toml ] && ok "conffiles: $conffiles" || fail "conffiles is '$conffiles'"
    echo "--- dpkg-deb -c $(basename "$deb")"
    dpkg-deb -c "$deb" | tee "$work/deb-contents.txt"
    while read -r f; do
      grep -q " \./$f\$" "$work/deb-contents.txt" && ok "package has /$f" || fail "package lacks /$f"
    done < <(expected_files)
    if grep -Eq " \./(usr/local|home|tmp|work)/" "$work/deb-contents.txt"; then fail "package holds files outside /usr and /etc"; fi
    # Captured first: under pipefail, grep -q quitting early would SIGPIPE tar and fail the pipe.
    packaged_unit="$(dpkg-deb --fsys-tarfile "$deb" | tar -xOf - ./usr/lib/systemd/system/diminishd.service)"
    grep -qx "ExecStart=/usr/bin/diminishd --config /etc/diminish/diminish.toml" <<<"$packaged_unit" \
      && ok "packaged unit: ExecStart=/usr/bin/diminishd --config /etc/diminish/diminish.toml" || fail "packaged unit's ExecStart"

    # Install into a scratch root: dpkg runs the maintainer scripts there with DPKG_ROOT set
    # (no chroot), as in a container without systemd as PID 1. Dependencies are the host's.
    mkdir -p "$scratch/var/lib/dpkg/info" "$scratch/var/lib/dpkg/updates" "$scratch/etc"
    touch "$scratch/var/lib/dpkg/status" "$scratch/var/lib/dpkg/available"
    # A system's accounts to start from: the host's users and groups, without render and gpio.
    cp /etc/passwd "$scratch/etc/passwd"
    grep -Ev '^(render|gpio):' /etc/group > "$scratch/etc/group"
    if dpkg_scratch --force-depends -i "$deb" > "$work/dpkg-install.log" 2>&1; then
      ok "dpkg --root=$scratch -i: installed and configured (postinst exit 0)"
    else
      cat "$work/dpkg-install.log"
      fail "dpkg --root -i"
    fi
    grep -qx "Status: install ok installed" <<<"$(dpkg_scratch -s diminish 2>/dev/null || true)" && ok "dpkg -s: install ok installed" \
      || fail "dpkg --root -s diminish is not 'install ok installed'"
    grep -q '^diminish:' "$scratch/etc/passwd" && ok "postinst created the diminish user" || fail "no diminish user in the scratch /etc/passwd"
    for g in diminish render gpio video; do
      grep -q "^$g:" "$scratch/etc/group" && ok "group $g exists" || fail "no group $g in the scratch /etc/group"
    done
    wants="$scratch/etc/systemd/system/multi-user.target.wants/diminishd.service"
    if command -v systemctl >/dev/null 2>&1; then
      [ -L "$wants" ] && ok "postinst enabled diminishd.service ($(readlink "$wants"))" || fail "diminishd.service not enabled in the scratch root"
    fi
    check_layout "$scratch"
    finish
    ;;

  daemon)
    [ "$has_diminishd" = 1 ] && [ "$has_diminishctl" = 1 ] || skip "diminishd/diminishctl are not in this build"
    bin="$scratch/usr/bin"
    [ -x "$bin/diminishd" ] || { fail "no installed $bin/diminishd (install.deb failed?)"; finish; }
    config="$scratch/etc/diminish/diminish.toml"
    state="$work/daemon-state" run="$work/daemon-run"
    rm -rf "$state" "$run" && mkdir -p "$state" "$run"
    overrides=(--config "$config" --set "store.state_dir=$state" --set "daemon.socket=$run/diminishd.sock")
    "$bin/diminishd" --version && ok "installed diminishd --version" || fail "installed diminishd --version"
    if "$bin/diminishd" "${overrides[@]}" --print-config > "$work/print-config.txt" 2>&1; then
      grep -q "$run/diminishd.sock" "$work/print-config.txt" && ok "installed diminishd --print-config shows the overrides" \
        || fail "--print-config does not show daemon.socket=$run/diminishd.sock"
    else
      cat "$work/print-config.txt"
      fail "installed diminishd --print-config"
    fi

    # Start the installed daemon on the installed config (state and socket moved to temporary
    # directories) and ask it for its status with the installed client.
    "$bin/diminishd" "${overrides[@]}" > "$work/daemon.log" 2>&1 &
    pid=$!
    for _ in $(seq 1 100); do [ -S "$run/diminishd.sock" ] && break; sleep 0.1; done
    if "$bin/diminishctl" --socket "$run/diminishd.sock" status > "$work/status.txt" 2>&1; then
      ok "installed diminishctl status answers: $(head -n 3 "$work/status.txt" | tr '\n' ' ')"
    else
      cat "$work/status.txt" "$work/daemon.log"
      fail "diminishctl status against the installed daemon"
    fi
    stop_process "$pid"
    [ "$stopped" = 0 ] && ok "SIGTERM: diminishd exited 0" || { cat "$work/daemon.log"; fail "diminishd after SIGTERM: $stopped (hung: not within 30 s)"; }

    # Socket activation, as diminishd.socket does it: the listening socket is inherited (LISTEN_FDS).
    if command -v systemd-socket-activate >/dev/null 2>&1; then
      activated="$run/activated.sock"
      systemd-socket-activate -l "$activated" "$bin/diminishd" "${overrides[@]}" --set "daemon.socket=$activated" \
        > "$work/activated.log" 2>&1 &
      pid=$!
      for _ in $(seq 1 50); do [ -S "$activated" ] && break; sleep 0.1; done
      if timeout 20 "$bin/diminishctl" --socket "$activated" status > "$work/status-activated.txt" 2>&1; then
        ok "socket activation: diminishctl status answers on the inherited socket"
      else
        cat "$work/status-activated.txt" "$work/activated.log"
        fail "socket activation: no status on the inherited socket"
      fi
      stop_process "$pid"
      [ "$stopped" = 0 ] && ok "socket activation: SIGTERM, exit 0" || { cat "$work/activated.log"; fail "socket-activated diminishd after SIGTERM: $stopped"; }
    else
      echo "NOTE: systemd-socket-activate missing; socket activation not shown"
    fi
    echo "NOTE: the daemon under systemd (sandbox, User=, READY=1/WATCHDOG=1, Restart=) is install.systemd's part"
    finish
    ;;

  purge)
    [ -d "$scratch/var/lib/dpkg" ] || skip "no scratch root (install.deb did not run)"
    mkdir -p "$scratch/var/lib/diminish/models"  # state the purge must delete
    if dpkg_scratch --purge diminish > "$work/dpkg-purge.log" 2>&1; then ok "dpkg --root --purge diminish"; else
      cat "$work/dpkg-purge.log"; fail "dpkg --root --purge diminish"; fi
    before=$failures
    while read -r f; do
      if [ -e "$scratch/$f" ]; then fail "/$f still there after purge"; fi
    done < <(expected_files)
    if [ -e "$scratch/var/lib/diminish" ]; then fail "purge kept /var/lib/diminish"; fi
    if [ -e "$scratch/etc/systemd/system/multi-user.target.wants/diminishd.service" ]; then fail "purge left the enable symlink"; fi
    if [ "$failures" -eq "$before" ]; then ok "purge removed the files, the state directory and the enable symlink"; fi
    finish
    ;;

  dpkg)
    # The package for real, on this machine: only where asked to (CI containers set DIMINISH_TEST_DPKG=1).
    [ "${DIMINISH_TEST_DPKG:-0}" = 1 ] || skip "set DIMINISH_TEST_DPKG=1 to install the package on this machine (CI does)"
    [ "$(id -u)" -eq 0 ] || skip "installing with dpkg needs root"
    deb="$(deb_file)"
    [ -n "$deb" ] || { fail "no package (install.deb failed?)"; finish; }
    if [ "$(dpkg-query -W -f='${Status}' diminish 2>/dev/null || true)" = "install ok installed" ]; then
      skip "a diminish package is already installed here; not touching it"
    fi
    if dpkg -i "$deb" > "$work/dpkg-real.log" 2>&1; then ok "dpkg -i $(basename "$deb")"; else
      cat "$work/dpkg-real.log"; fail "dpkg -i (postinst without systemd as PID 1?)"; fi
    cat "$work/dpkg-real.log"
    id diminish && ok "user diminish: $(id diminish)" || fail "no user diminish"
    [ -d /run/systemd/system ] || echo "NOTE: systemd is not PID 1 here: the postinst enabled the service without starting it"
    if [ "$has_diminishd" = 1 ]; then
      /usr/bin/diminishd --config /etc/diminish/diminish.toml --print-config > "$work/print-config-real.txt" 2>&1 \
        && ok "/usr/bin/diminishd --print-config on /etc/diminish/diminish.toml" \
        || { cat "$work/print-config-real.txt"; fail "/usr/bin/diminishd --print-config"; }
    fi
    /usr/bin/diminish --version > /dev/null && ok "/usr/bin/diminish --version" || fail "/usr/bin/diminish --version"
    if dpkg --purge diminish > "$work/dpkg-real-purge.log" 2>&1; then ok "dpkg --purge diminish"; else
      cat "$work/dpkg-real-purge.log"; fail "dpkg --purge diminish"; fi
    if [ -e /usr/bin/diminish ]; then fail "/usr/bin/diminish still there after purge"; fi
    finish
    ;;

  systemd)
    # The package under a real systemd: boot_systemd.sh starts one as PID 1 of private namespaces
    # on an overlay of this machine (nothing persists), then dpkg installs the package there and
    # the postinst starts the service through systemd, sandbox and all.
    [ "$has_diminishd" = 1 ] && [ "$has_diminishctl" = 1 ] || skip "diminishd/diminishctl are not in this build"
    [ "$(id -u)" -eq 0 ] || skip "booting a private systemd needs root"
    [ -x /lib/systemd/systemd ] || skip "systemd is not installed"
    need unshare
    need nsenter
    deb="$(deb_file)"
    [ -n "$deb" ] || { fail "no package (install.deb failed?)"; finish; }
    base="$work/systemd-boot"
    mkdir -p "$base"
    bash "$(dirname "$0")/boot_systemd.sh" "$base" "$work" > "$work/boot.log" 2>&1 &
    boot=$!
    pid1=""
    # shellcheck disable=SC2317  # called by the EXIT trap
    stop_systemd() {
      if [ -n "$pid1" ]; then kill -s SIGRTMIN+4 "$pid1" 2>/dev/null || true; fi
      for _ in $(seq 1 100); do kill -0 "$boot" 2>/dev/null || break; sleep 0.1; done
      # Still up after 10 s: killing the namespace's PID 1 ends everything inside it.
      if [ -n "$pid1" ]; then kill -KILL "$pid1" 2>/dev/null || true; fi
      wait "$boot" 2>/dev/null || true
      find /sys/fs/cgroup -depth -type d -path '*/diminish-install-test*' -exec rmdir {} \; 2>/dev/null || true
    }
    trap stop_systemd EXIT
    for _ in $(seq 1 100); do
      pid1="$(pgrep -P "$boot" 2>/dev/null | head -n 1 || true)"
      [ -n "$pid1" ] && [ "$(cat "/proc/$pid1/comm" 2>/dev/null)" = systemd ] && break
      kill -0 "$boot" 2>/dev/null || break
      pid1=""; sleep 0.1
    done
    [ -n "$pid1" ] || { cat "$work/boot.log"; skip "could not boot a private systemd here (namespaces or overlayfs not allowed)"; }
    inside() { nsenter -t "$pid1" -p -m -n -u -i -r -w "$@"; }
    state=""
    for _ in $(seq 1 120); do  # its bus socket appears a moment after PID 1 starts
      state="$(inside systemctl is-system-running 2>&1 || true)"
      case "$state" in running|degraded) break ;; esac
      sleep 0.5
    done
    case "$state" in running|degraded) ok "private systemd $(inside systemctl --version | head -n 1 | cut -d' ' -f2) booted: $state" ;;
      *) cat "$work/boot.log"; skip "the private systemd did not come up here ($state): cgroups or mounts not allowed?" ;; esac

    if inside dpkg -i "$deb" > "$work/dpkg-systemd.log" 2>&1; then ok "dpkg -i under systemd (postinst started the service)"; else
      cat "$work/dpkg-systemd.log"; fail "dpkg -i under systemd"; fi
    journal() { inside journalctl -u diminishd --no-pager -n 40 | sed 's/^/  journal: /'; }
    show() { inside systemctl show diminishd -p "$1" --value; }
    if [ "$(inside systemctl is-active diminishd)" = active ]; then
      ok "diminishd.service active (Type=notify: READY=1 reached systemd); enabled: $(inside systemctl is-enabled diminishd)"
    else
      inside systemctl status diminishd --no-pager || true; journal; fail "diminishd.service is not active"; finish
    fi
    status_text="$(show StatusText)"
    [ -n "$status_text" ] && ok "STATUS= from the daemon: $status_text" || fail "no STATUS= text from the daemon"
    main_pid="$(show MainPID)"
    ids="$(inside ps -o user=,group=,supgrp= -p "$main_pid")"
    grep -q '^diminish *diminish .*video' <<<"$ids" && grep -q render <<<"$ids" && grep -q gpio <<<"$ids" \
      && ok "runs as user/group/supplementary groups: $ids" || fail "credentials: '$ids'"
    sandbox="$(inside grep -E '^(NoNewPrivs|Seccomp|CapEff):' "/proc/$main_pid/status" | tr -s '\t\n' '  ')"
    grep -q 'NoNewPrivs: 1' <<<"$sandbox" && grep -q 'Seccomp: 2' <<<"$sandbox" && grep -q 'CapEff: 0000000000000000' <<<"$sandbox" \
      && ok "sandbox applied: $sandbox" || fail "sandbox not applied: $sandbox"
    if inside diminishctl status > "$work/status-systemd.txt" 2>&1; then
      ok "diminishctl status on /run/diminish/diminishd.sock: $(head -n 3 "$work/status-systemd.txt" | tr '\n' ' ')"
    else
      cat "$work/status-systemd.txt"; journal; fail "diminishctl status against the service"
    fi
    echo "--- systemd-analyze security diminishd.service (the running unit)"
    inside systemd-analyze security --no-pager diminishd.service | grep -E '✗|Overall' || true

    # Watchdog: past WatchdogSec the daemon is still the same process, never restarted.
    watchdog_s=$(( $(show WatchdogUSec | sed 's/s$//') + 5 ))
    sleep "$watchdog_s"
    [ "$(show MainPID)" = "$main_pid" ] && [ "$(show NRestarts)" = 0 ] && [ "$(inside systemctl is-active diminishd)" = active ] \
      && ok "after ${watchdog_s}s (WatchdogSec + 5 s) still pid $main_pid, 0 restarts: WATCHDOG=1 arrives" \
      || { journal; fail "watchdog: pid $(show MainPID), restarts $(show NRestarts)"; }

    # Restart=on-failure: a crash brings it back.
    inside kill -SEGV "$main_pid"
    for _ in $(seq 1 100); do [ "$(show NRestarts)" = 1 ] && [ "$(inside systemctl is-active diminishd)" = active ] && break; sleep 0.1; done
    [ "$(show NRestarts)" = 1 ] && [ "$(inside systemctl is-active diminishd)" = active ] \
      && ok "SIGSEGV: restarted (Restart=on-failure), now pid $(show MainPID)" || { journal; fail "no restart after SIGSEGV"; }

    # Socket activation: the service stopped, the socket unit listening; the first client starts it.
    inside systemctl stop diminishd.service
    inside systemctl start diminishd.socket
    [ "$(inside systemctl is-active diminishd.service)" != active ] || fail "diminishd.service still active"
    if inside timeout 30 diminishctl status > "$work/status-socket.txt" 2>&1 \
        && [ "$(inside systemctl is-active diminishd.service)" = active ]; then
      ok "socket activation: a diminishctl connection started diminishd.service (TriggeredBy=$(show TriggeredBy))"
    else
      cat "$work/status-socket.txt"; journal; fail "socket activation"
    fi
    inside systemctl restart diminishd.service
    inside timeout 30 diminishctl status > /dev/null 2>&1 && inside test -S /run/diminish/diminishd.sock \
      && ok "service restarted under the socket unit: socket kept, status answers" || fail "socket lost across a restart"

    if inside dpkg --purge diminish > "$work/dpkg-systemd-purge.log" 2>&1; then ok "dpkg --purge under systemd"; else
      cat "$work/dpkg-systemd-purge.log"; fail "dpkg --purge under systemd"; fi
    inside systemctl is-active diminishd.service diminishd.socket > "$work/after-purge.txt" 2>&1 || true
    if grep -qx active "$work/after-purge.txt"; then fail "a unit is still active after purge"; else ok "purge stopped the service and the socket"; fi
    finish
    ;;

  *) echo "install_test: unknown step $step" >&2; exit 2 ;;
esac
