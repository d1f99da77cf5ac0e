# tools/: thin command-line front ends over algo/ and hal/, and the synthetic-sequence generator.
add_subdirectory(synth)
add_subdirectory(diminishctl)  # the daemon's command-line client

add_executable(diminish
  diminish/main.cpp
  diminish/cmd_model.cpp
  diminish/cmd_replay.cpp
  diminish/cmd_bench.cpp
  diminish/cmd_config.cpp
  diminish/cmd_synth.cpp
  diminish/cmd_capture.cpp
  diminish/cmd_bench_capture.cpp
  diminish/cmd_bench_render.cpp
  diminish/cmd_bench_run.cpp
  diminish/cmd_run.cpp
  diminish/cmd_eval.cpp
  diminish/cmd_bench_reloc.cpp
  diminish/run_support.cpp
  diminish/cmd_record.cpp
  diminish/cmd_replay_to_v4l2.cpp
  diminish/cmd_calibrate.cpp
  diminish/calibration_lookup.cpp
)
# The eval sequences (sequence files, loading, pre-observing): `eval` and `bench reloc`, and their tests.
add_library(diminish_eval_sequence STATIC diminish/eval_sequence.cpp)
target_link_libraries(diminish_eval_sequence PUBLIC diminish_eval diminish_dr diminish_capture diminish_config diminish_hal
  PRIVATE PkgConfig::TOMLPLUSPLUS)
target_compile_definitions(diminish_eval_sequence PRIVATE DIMINISH_SHARED_DIR="${DIMINISH_SHARED_DIR}"
  DIMINISH_VISP_IMAGES_DIR="${DIMINISH_VISP_IMAGES_DIR}" DIMINISH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

target_link_libraries(diminish PRIVATE diminish_eval_sequence diminish_algo diminish_hal diminish_config diminish_synth CLI11::CLI11 nlohmann_json::nlohmann_json)
target_compile_definitions(diminish PRIVATE DIMINISH_SHARED_DIR="${DIMINISH_SHARED_DIR}"
  DIMINISH_VISP_IMAGES_DIR="${DIMINISH_VISP_IMAGES_DIR}" DIMINISH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(diminish PRIVATE diminish_capture)
target_link_libraries(diminish PRIVATE diminish_render diminish_hal_gpu)  # bench render
target_link_libraries(diminish PRIVATE diminish_dr diminish_eval)  # run, eval, bench run
target_link_libraries(diminish PRIVATE diminish_config_mapping)  # shared with the daemon
target_link_libraries(diminish PRIVATE diminish_calib)  # calibrate; capture and run find stored calibrations
