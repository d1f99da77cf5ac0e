# Debian package through CPack (tools/package.sh builds it into build/): `cpack -G DEB` in a build
# directory. The package installs under /usr with the configuration in /etc; cmake/Install.cmake
# writes the unit for that prefix (CPack installs with DESTDIR, so install-time paths are the real ones).
set(CPACK_GENERATOR "DEB")
set(CPACK_PACKAGE_NAME "diminish")
set(CPACK_PACKAGE_VENDOR "diminish")
set(CPACK_PACKAGE_CONTACT "diminish maintainers <diminish@localhost>")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "${PROJECT_DESCRIPTION}")
set(CPACK_PACKAGE_DESCRIPTION "diminish makes an object disappear from a live camera view: it builds a \
textured 3D model of the empty scene (pre-observation), then tracks the camera against it and \
re-renders the hidden background over the object on the GPU. This package holds the diminishd \
appliance daemon with its systemd unit, the diminishctl client and the diminish offline tool.")
set(CPACK_PACKAGE_VERSION "${PROJECT_VERSION}")
set(CPACK_SET_DESTDIR ON)
set(CPACK_INSTALL_PREFIX "/usr")
set(CPACK_PACKAGING_INSTALL_PREFIX "/usr")
set(CPACK_STRIP_FILES ON)

set(CPACK_DEBIAN_FILE_NAME "DEB-DEFAULT")  # diminish_<version>_<arch>.deb
set(CPACK_DEBIAN_PACKAGE_SECTION "video")
set(CPACK_DEBIAN_PACKAGE_PRIORITY "optional")
# Library dependencies come from dpkg-shlibdeps on the installed executables. Mesa's EGL vendor
# library and DRI drivers are loaded at run time (libglvnd), so shlibdeps cannot see them; libcamera's
# pipeline handlers need its IPA modules.
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
set(CPACK_DEBIAN_PACKAGE_DEPENDS "libegl-mesa0, libgl1-mesa-dri, passwd")
set(CPACK_DEBIAN_PACKAGE_RECOMMENDS "systemd, udev, libcamera-ipa")
set(CPACK_DEBIAN_PACKAGE_CONTROL_EXTRA
  "${CMAKE_CURRENT_LIST_DIR}/debian/postinst"
  "${CMAKE_CURRENT_LIST_DIR}/debian/prerm"
  "${CMAKE_CURRENT_LIST_DIR}/debian/postrm"
  "${CMAKE_CURRENT_LIST_DIR}/debian/conffiles")
set(CPACK_DEBIAN_PACKAGE_CONTROL_STRICT_PERMISSION ON)

include(CPack)
