# `cmake --install` layout (docs/install.md):
#   <prefix>/bin/                       diminish, diminishd, diminishctl (those this build has)
#   <sysconfdir>/diminish/diminish.toml the configuration (/etc with prefix /usr, else <prefix>/etc)
#   <prefix>/lib/systemd/system/        diminishd.service, diminishd.socket
#   <prefix>/lib/sysusers.d/            diminish.conf (the system user and the device groups)
#   <prefix>/lib/udev/rules.d/          60-diminish.rules (gpiochip and dma_heap permissions)
#   <prefix>/share/doc/diminish/        README.md and docs/
# The unit names the installed paths, so it is written at install time from the prefix being
# installed to: `cmake --install build --prefix /usr` and the Debian package (CPack with DESTDIR,
# cmake/Packaging.cmake) get a unit whose ExecStart and --config match where the files went.
include(GNUInstallDirs)

set(DIMINISH_SYSTEMD_UNIT_DIR "lib/systemd/system" CACHE STRING "systemd system units, relative to the prefix")
set(DIMINISH_SYSUSERS_DIR "lib/sysusers.d" CACHE STRING "sysusers.d files, relative to the prefix")
set(DIMINISH_UDEV_RULES_DIR "lib/udev/rules.d" CACHE STRING "udev rules, relative to the prefix")

install(FILES ${CMAKE_SOURCE_DIR}/README.md DESTINATION ${CMAKE_INSTALL_DOCDIR})
install(DIRECTORY ${CMAKE_SOURCE_DIR}/docs/ DESTINATION ${CMAKE_INSTALL_DOCDIR} FILES_MATCHING PATTERN "*.md")
install(FILES ${CMAKE_SOURCE_DIR}/systemd/sysusers-diminish.conf
        DESTINATION ${DIMINISH_SYSUSERS_DIR} RENAME diminish.conf)
install(FILES ${CMAKE_SOURCE_DIR}/systemd/60-diminish.rules DESTINATION ${DIMINISH_UDEV_RULES_DIR})

# Configure-time values the install script needs (it runs without this CMake scope).
install(CODE "
  set(DIMINISH_SOURCE_DIR \"${CMAKE_SOURCE_DIR}\")
  set(DIMINISH_STAGING_DIR \"${CMAKE_BINARY_DIR}/install-staging\")
  set(DIMINISH_REL_BINDIR \"${CMAKE_INSTALL_BINDIR}\")
  set(DIMINISH_REL_DOCDIR \"${CMAKE_INSTALL_DOCDIR}\")
  set(DIMINISH_REL_UNITDIR \"${DIMINISH_SYSTEMD_UNIT_DIR}\")")
install(SCRIPT ${CMAKE_CURRENT_LIST_DIR}/InstallSystemFiles.cmake)

# The executables are installed once every directory has been read, so the daemon's targets count
# whatever the order of add_subdirectory() in the top CMakeLists.txt.
function(diminish_install_programs)
  foreach(_exe diminish diminishd diminishctl)
    if(TARGET ${_exe})
      install(TARGETS ${_exe} RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
    else()
      message(STATUS "install: no target ${_exe} in this build, not installed")
    endif()
  endforeach()
endfunction()
cmake_language(DEFER DIRECTORY ${CMAKE_SOURCE_DIR} CALL diminish_install_programs)
