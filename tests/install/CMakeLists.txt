# Install and package checks (label install; docs/install.md). One script, one step per test:
#   install.layout   cmake --install into a DESTDIR, file layout, systemd-analyze verify + security
#   install.deb      CPack DEB, dpkg-deb -I/-c, dpkg --root install into a scratch root (postinst runs)
#   install.daemon   the installed diminishd: --print-config, start it, diminishctl status, socket activation
#   install.systemd  the package under a private systemd booted as PID 1 of new namespaces (root only):
#                    the postinst starts the sandboxed service, READY/STATUS/watchdog, restart, socket activation
#   install.purge    dpkg --root --purge of the scratch root
#   install.dpkg     the package installed for real with dpkg and purged (CI only: DIMINISH_TEST_DPKG=1)
# Steps that need something missing (systemd-analyze, dpkg-deb, the daemon targets) exit 77: skipped.
set(_script ${CMAKE_CURRENT_SOURCE_DIR}/install_test.sh)
set(_work ${CMAKE_BINARY_DIR}/install-test)
# Evaluated once all targets are known, so the daemon counts whatever the add_subdirectory() order.
set(_has "--has-diminishd=$<TARGET_EXISTS:diminishd>" "--has-diminishctl=$<TARGET_EXISTS:diminishctl>")

foreach(_step layout deb daemon systemd purge dpkg)
  add_test(NAME install.${_step}
           COMMAND bash ${_script} ${_step} ${_has} --build=${CMAKE_BINARY_DIR} --source=${CMAKE_SOURCE_DIR} --work=${_work})
  set_tests_properties(install.${_step} PROPERTIES LABELS install SKIP_RETURN_CODE 77 TIMEOUT 600)
endforeach()
set_tests_properties(install.deb PROPERTIES FIXTURES_SETUP diminish_deb)
set_tests_properties(install.daemon install.systemd install.dpkg PROPERTIES FIXTURES_REQUIRED diminish_deb)
set_tests_properties(install.purge PROPERTIES FIXTURES_CLEANUP diminish_deb)
# install.dpkg changes the machine itself (a user, /usr/bin/diminish*), install.systemd overlays it
# and boots a service manager: neither runs beside anything else.
set_tests_properties(install.dpkg install.systemd PROPERTIES RUN_SERIAL ON)
