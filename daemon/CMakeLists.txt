# daemon/: diminishd, the appliance daemon (docs/daemon.md). It links algo/, hal/ and config/;
# never tools/.
#
# Parts of hal/ other helpers are still landing (the live camera factory, frame sinks, GPIO
# buttons) are used when hal/CMakeLists.txt builds them; until then the daemon replays only,
# writes to the null output, and has no buttons, and says so at run time.
file(READ ${CMAKE_SOURCE_DIR}/hal/CMakeLists.txt _hal_cmake)
foreach(_part CAMERA_FACTORY:open_camera_source.cpp OUTPUT_FACTORY:open_frame_sink.cpp BUTTONS:open_button_source.cpp)
  string(REPLACE ":" ";" _pair ${_part})
  list(GET _pair 0 _name)
  list(GET _pair 1 _file)
  string(FIND "${_hal_cmake}" "${_file}" _at)
  if(_at GREATER -1)
    set(DIMINISHD_HAVE_${_name} 1)
  else()
    set(DIMINISHD_HAVE_${_name} 0)
  endif()
endforeach()
pkg_check_modules(LIBSYSTEMD IMPORTED_TARGET libsystemd)
if(LIBSYSTEMD_FOUND)
  set(DIMINISHD_HAVE_SYSTEMD 1)
else()
  set(DIMINISHD_HAVE_SYSTEMD 0)
endif()
message(STATUS "diminishd: camera factory=${DIMINISHD_HAVE_CAMERA_FACTORY} outputs=${DIMINISHD_HAVE_OUTPUT_FACTORY} "
               "buttons=${DIMINISHD_HAVE_BUTTONS} systemd=${DIMINISHD_HAVE_SYSTEMD}")
configure_file(diminishd_build.h.in ${CMAKE_BINARY_DIR}/generated/diminishd_build.h @ONLY)

add_library(diminish_daemon STATIC
  event_loop.cpp
  control_server.cpp
  engine.cpp
  daemon.cpp
  state_dir.cpp
  option_checks.cpp
  protocol_json.cpp
  systemd_notify.cpp
)
target_include_directories(diminish_daemon PUBLIC ${CMAKE_CURRENT_SOURCE_DIR} ${CMAKE_BINARY_DIR}/generated)
target_link_libraries(diminish_daemon PUBLIC diminish_config diminish_config_mapping diminish_dr diminish_capture diminish_calib diminish_hal
  diminish_hal_gpu nlohmann_json::nlohmann_json Threads::Threads)
if(LIBSYSTEMD_FOUND)
  target_link_libraries(diminish_daemon PRIVATE PkgConfig::LIBSYSTEMD)
endif()

add_executable(diminishd main.cpp)
target_link_libraries(diminishd PRIVATE diminish_daemon CLI11::CLI11)
