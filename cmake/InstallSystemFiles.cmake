# Runs at install time (install(SCRIPT) from cmake/Install.cmake): writes the systemd units for the
# prefix being installed to and installs the configuration file. CMAKE_INSTALL_PREFIX here is the
# install-time prefix (`cmake --install --prefix`, or /usr under CPack); DESTDIR is honoured by
# file(INSTALL) for absolute destinations.

# GNU rule: the system configuration directory of prefix /usr is /etc.
if(CMAKE_INSTALL_PREFIX STREQUAL "/usr")
  set(_sysconfdir "/etc")
else()
  set(_sysconfdir "${CMAKE_INSTALL_PREFIX}/etc")
endif()
set(DIMINISH_INSTALL_BINDIR "${CMAKE_INSTALL_PREFIX}/${DIMINISH_REL_BINDIR}")
set(DIMINISH_INSTALL_DOCDIR "${CMAKE_INSTALL_PREFIX}/${DIMINISH_REL_DOCDIR}")
set(DIMINISH_INSTALL_CONFIG "${_sysconfdir}/diminish/diminish.toml")

# One staging folder per destination: CPack and `cmake --install` may run at the same time.
string(MD5 _destination "$ENV{DESTDIR}|${CMAKE_INSTALL_PREFIX}")
set(_staging "${DIMINISH_STAGING_DIR}/${_destination}")
foreach(_unit diminishd.service diminishd.socket)
  configure_file("${DIMINISH_SOURCE_DIR}/systemd/${_unit}.in" "${_staging}/${_unit}" @ONLY)
endforeach()
file(INSTALL "${_staging}/diminishd.service" "${_staging}/diminishd.socket"
     DESTINATION "${CMAKE_INSTALL_PREFIX}/${DIMINISH_REL_UNITDIR}")

# The configuration: a file the administrator edited is kept; the new default goes beside it.
set(_config_src "${DIMINISH_SOURCE_DIR}/config/diminish.toml")
set(_config_dst "$ENV{DESTDIR}${DIMINISH_INSTALL_CONFIG}")
if(EXISTS "${_config_dst}")
  file(SHA256 "${_config_src}" _new)
  file(SHA256 "${_config_dst}" _old)
  if(NOT _new STREQUAL _old)
    message(STATUS "Keeping the edited ${_config_dst}; the new default is diminish.toml.default beside it")
    file(INSTALL "${_config_src}" DESTINATION "${_sysconfdir}/diminish" RENAME diminish.toml.default)
    return()
  endif()
endif()
file(INSTALL "${_config_src}" DESTINATION "${_sysconfdir}/diminish")
