# Integration tests of diminishd, driven through its socket with diminishctl (label
# `integration`): the appliance end to end on the real ViSP cube sequence, and the control
# socket under bad input, sd_notify, a missing camera and bad configuration.
add_executable(diminish_occluded_sequence make_occluded_sequence.cpp)
target_link_libraries(diminish_occluded_sequence PRIVATE diminish_config_mapping diminish_eval diminish_hal nlohmann_json::nlohmann_json)
set_target_properties(diminish_occluded_sequence PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)

diminish_add_test(test_daemon_integration SOURCES test_daemon_lifecycle.cpp test_daemon_protocol.cpp test_daemon_robustness.cpp
  test_daemon_web.cpp daemon_harness.cpp
  LABELS integration)
target_link_libraries(test_daemon_integration PRIVATE nlohmann_json::nlohmann_json)
target_compile_definitions(test_daemon_integration PRIVATE DIMINISH_TEST_BIN_DIR="${CMAKE_BINARY_DIR}/tests")
add_dependencies(test_daemon_integration diminishd diminishctl diminish diminish_occluded_sequence)
