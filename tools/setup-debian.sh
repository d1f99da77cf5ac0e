#!/usr/bin/env bash
# Installs every Debian 12 package diminish needs to build, test and run its demo.
# Idempotent: apt-get skips what is already installed. Run as root (or with sudo).
set -euo pipefail

# Build toolchain.
BUILD=(build-essential cmake ninja-build pkg-config git)
BUILD+=(mold)  # the linker: ~4x faster than GNU ld on the test executables (CMakeLists.txt uses it when found)
# Libraries the code links against (README.md says why each one is there).
LIBS=(
  libopencv-dev libeigen3-dev libsqlite3-dev
  nlohmann-json3-dev libtomlplusplus-dev libcli11-dev
  libegl-dev libgles-dev libegl-mesa0 libgl1-mesa-dri libgbm-dev libdrm-dev
  libcamera-dev libgpiod-dev libsystemd-dev linux-libc-dev
  libcamera-ipa  # libcamera's image-processing modules: without them pipelines such as vimc list no camera
  libceres-dev
  libmicrohttpd-dev  # the setup page's HTTP server (daemon/web), the one systemd-journal-gatewayd uses
  libopencv-contrib-dev  # opencv_aruco: ChArUco boards for `diminish calibrate` (libopencv-dev pulls it in too)
)
# Tests and the demo: GoogleTest, real camera sequences, COLMAP to read our exports back.
TEST=(libgtest-dev libgmock-dev googletest visp-images-data colmap sqlite3)
# The soak (tools/soak.sh) reads the daemon's status JSON with jq.
TEST+=(jq)
TEST+=(chromium python3-websocket curl)  # the setup page in a real headless browser, driven over the DevTools protocol (tests/web)
# Install checks (tests/install): systemd-analyze verify/security and systemd-socket-activate,
# dpkg-shlibdeps and file for the CPack Debian package (tools/package.sh).
TEST+=(systemd dpkg-dev file)
# HIL suite (tests/hil, docs/hil.md): QEMU boots Debian's kernel (fetched with apt-get download,
# never installed) with real drivers; modules are built with gcc-12 + make against its headers;
# busybox-static + cpio + kmod make the initramfs; v4l2loopback-source is the out-of-tree driver;
# v4l-utils, ffmpeg, libcamera-tools, gpiod and libdrm-tests are what guest scripts call.
TEST+=(qemu-system-x86 busybox-static cpio kmod gcc-12 make bc libelf-dev xz-utils bzip2 v4l2loopback-source
  v4l-utils ffmpeg libcamera-tools gpiod libdrm-tests)

# Reliability (docs/reliability.md): clang-16 with libFuzzer and the sanitizer runtimes for
# tools/fuzz.sh and tools/sanitize.sh (GCC's sanitizers have no libFuzzer).
TEST+=(clang-16 libfuzzer-16-dev libclang-rt-16-dev llvm-16)  # llvm-16: llvm-symbolizer for readable stacks

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi

missing=()
for p in "${BUILD[@]}" "${LIBS[@]}" "${TEST[@]}"; do
  [ "$(dpkg-query -W -f='${Status}' "$p" 2>/dev/null || true)" = "install ok installed" ] || missing+=("$p")
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "setup: all ${#BUILD[@]}+${#LIBS[@]}+${#TEST[@]} packages already installed"
  exit 0
fi

echo "setup: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
echo "setup: done"
