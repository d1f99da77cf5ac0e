#!/usr/bin/env bash
# Builds the Debian package build/diminish_<version>_<arch>.deb (CPack, cmake/Packaging.cmake).
# Install it with: sudo apt install ./build/diminish_*.deb   (docs/install.md)
# BUILD_DIR=dir packages another build directory; tools/setup-debian.sh installs dpkg-dev and file.
set -euo pipefail
cd "$(dirname "$0")/.."
build="${BUILD_DIR:-build}"
cmake -S . -B "$build" -G Ninja -DCMAKE_BUILD_TYPE="${BUILD_TYPE:-RelWithDebInfo}" > /dev/null
# Only what the package holds (tests are not installed).
cmake --build "$build" -j "$(nproc)" --target diminish diminishd diminishctl
rm -rf "$build/_CPack_Packages"
cpack -G DEB --config "$build/CPackConfig.cmake" -B "$build"
rm -rf "$build/_CPack_Packages"  # the staging tree; the .deb is what counts
ls -l "$build"/diminish_*.deb
