# daemon/: diminishd, the appliance daemon (docs/daemon.md). It links algo/, hal/ and config/;
# never tools/.
pkg_check_modules(LIBSYSTEMD IMPORTED_TARGET libsystemd)
if(LIBSYSTEMD_FOUND)
  set(DIMINISHD_HAVE_SYSTEMD 1)
else()
  set(DIMINISHD_HAVE_SYSTEMD 0)
endif()
message(STATUS "diminishd: systemd=${DIMINISHD_HAVE_SYSTEMD}")
configure_file(diminishd_build.h.in ${CMAKE_BINARY_DIR}/generated/diminishd_build.h @ONLY)

# The command table: plain data that diminishctl shares (tools/diminishctl links it, not the daemon).
add_library(diminish_protocol STATIC command_table.cpp)
target_link_libraries(diminish_protocol PUBLIC nlohmann_json::nlohmann_json)

# The setup page (docs/web.md): the HTTP server on libmicrohttpd, the preview feed, and the page's
# files compiled in (daemon/web, turned into byte arrays by web_assets.cmake at build time).
pkg_check_modules(LIBMICROHTTPD REQUIRED IMPORTED_TARGET libmicrohttpd)
set(DIMINISH_WEB_FILES index.html app.js style.css)
set(DIMINISH_WEB_SOURCES)
foreach(name IN LISTS DIMINISH_WEB_FILES)
  list(APPEND DIMINISH_WEB_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/web/${name})
endforeach()
string(REPLACE ";" "," DIMINISH_WEB_FILE_LIST "${DIMINISH_WEB_FILES}")  # one shell word
add_custom_command(
  OUTPUT ${CMAKE_BINARY_DIR}/generated/web_assets.cpp
  COMMAND ${CMAKE_COMMAND} -DOUTPUT=${CMAKE_BINARY_DIR}/generated/web_assets.cpp -DSOURCE_DIR=${CMAKE_CURRENT_SOURCE_DIR}/web
          -DFILES=${DIMINISH_WEB_FILE_LIST} -P ${CMAKE_CURRENT_SOURCE_DIR}/web/web_assets.cmake
  VERBATIM
  DEPENDS ${DIMINISH_WEB_SOURCES} ${CMAKE_CURRENT_SOURCE_DIR}/web/web_assets.cmake
  COMMENT "the setup page's files into web_assets.cpp")
add_library(diminish_web STATIC web_server.cpp preview_feed.cpp ${CMAKE_BINARY_DIR}/generated/web_assets.cpp)
target_link_libraries(diminish_web PUBLIC diminish_dr nlohmann_json::nlohmann_json Threads::Threads PRIVATE PkgConfig::LIBMICROHTTPD)

add_library(diminish_daemon STATIC
  event_loop.cpp
  control_server.cpp
  engine.cpp
  daemon.cpp
  commands.cpp
  calibration.cpp
  buttons.cpp
  wiring.cpp
  state_dir.cpp
  option_checks.cpp
  protocol_json.cpp
  systemd_notify.cpp
  web.cpp
)
# A command added to the table without its handler is a build error, not a runtime surprise.
set_source_files_properties(commands.cpp PROPERTIES COMPILE_OPTIONS -Werror=switch)
target_link_libraries(diminish_daemon PUBLIC diminish_web diminish_protocol diminish_config diminish_config_mapping diminish_dr diminish_capture diminish_calib diminish_hal
  diminish_hal_gpu nlohmann_json::nlohmann_json Threads::Threads)
if(LIBSYSTEMD_FOUND)
  target_link_libraries(diminish_daemon PRIVATE PkgConfig::LIBSYSTEMD)
endif()

add_executable(diminishd main.cpp)
target_link_libraries(diminishd PRIVATE diminish_daemon CLI11::CLI11)
