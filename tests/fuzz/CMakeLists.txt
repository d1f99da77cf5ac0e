# libFuzzer targets (docs/reliability.md): built when DIMINISH_FUZZ is on, with clang. Every
# library of the project is then compiled with -fsanitize=fuzzer-no-link (coverage for the
# fuzzer) and, with DIMINISH_SANITIZE, the sanitizers; each target here links libFuzzer's main.
# tools/fuzz.sh runs them; the seed corpora are corpus/<target>/.
function(diminish_add_fuzzer name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/fuzz)
  # The smoke: the checked-in corpus (and the regression inputs) replayed once, then 30 s of
  # fuzzing from it; any crash, leak or hang fails the test.
  add_test(NAME ${name}_smoke COMMAND bash ${PROJECT_SOURCE_DIR}/tools/fuzz.sh --smoke --bin ${CMAKE_BINARY_DIR}/fuzz
                                      --seconds 30 --out ${CMAKE_BINARY_DIR}/fuzz-smoke/${name} ${name})
  set_tests_properties(${name}_smoke PROPERTIES LABELS fuzz TIMEOUT 300)
endfunction()

diminish_add_fuzzer(fuzz_model_file SOURCES fuzz_model_file.cpp LIBS diminish_algo)
diminish_add_fuzzer(fuzz_image_decode SOURCES fuzz_image_decode.cpp LIBS diminish_algo)
diminish_add_fuzzer(fuzz_config SOURCES fuzz_config.cpp LIBS diminish_config)
diminish_add_fuzzer(fuzz_calibration_json SOURCES fuzz_calibration_json.cpp LIBS diminish_calib)
diminish_add_fuzzer(fuzz_datasets SOURCES fuzz_datasets.cpp LIBS diminish_hal)
target_compile_definitions(fuzz_datasets PRIVATE DIMINISH_DATASET_FIXTURES="${PROJECT_SOURCE_DIR}/tests/fixtures/datasets")
diminish_add_fuzzer(fuzz_pixel_conversion SOURCES fuzz_pixel_conversion.cpp LIBS diminish_hal)
diminish_add_fuzzer(fuzz_control_protocol SOURCES fuzz_control_protocol.cpp LIBS diminish_daemon)
diminish_add_fuzzer(fuzz_web_request SOURCES fuzz_web_request.cpp LIBS diminish_web)

# The model and calibration seeds are written by the current code (make_seeds.cpp); the checked-in
# copies are its output, regenerated with `build-fuzz/fuzz/fuzz_make_seeds tests/fuzz/corpus`.
add_executable(fuzz_make_seeds make_seeds.cpp)
target_link_libraries(fuzz_make_seeds PRIVATE diminish_calib)
set_target_properties(fuzz_make_seeds PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/fuzz)
