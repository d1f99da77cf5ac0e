# Unit tests: one executable per algo/ or hal/ area, registered with CTest through gtest_discover_tests.
include(GoogleTest)

# diminish_add_test(NAME SOURCES... [LABELS l...]) -- a GoogleTest executable linked with the libraries.
function(diminish_add_test name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LABELS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE diminish_algo diminish_hal diminish_config GTest::gtest_main GTest::gmock)
  target_compile_definitions(${name} PRIVATE
    DIMINISH_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
    DIMINISH_SHARED_DIR="${DIMINISH_SHARED_DIR}"
    DIMINISH_VISP_IMAGES_DIR="${DIMINISH_VISP_IMAGES_DIR}"
    DIMINISH_TEST_FIXTURES="${PROJECT_SOURCE_DIR}/tests/fixtures"
    DIMINISH_BIN_DIR="${CMAKE_BINARY_DIR}/bin")
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES LABELS "${ARG_LABELS}" SKIP_RETURN_CODE 77)
endfunction()

add_subdirectory(unit)
add_subdirectory(integration)  # diminishd through its socket (label integration, docs/daemon.md)
add_subdirectory(web)  # the setup page in headless chromium (label integration, docs/web.md)
add_subdirectory(hil)  # real kernel drivers under QEMU (label hil, docs/hil.md)
add_subdirectory(install)  # cmake --install, systemd units, Debian package (label install)
add_subdirectory(soak)  # diminishd for minutes on end: RSS, fds, threads, latency (label soak, tools/soak.sh)
