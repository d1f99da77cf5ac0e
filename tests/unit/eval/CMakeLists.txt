# `diminish eval`'s scoring primitives (algo/eval): the pasted 3D occluder, simulated lighting,
# the restoration metrics and the OpenCV inpainting baselines. One test runs on the ViSP cube
# with COLMAP reference poses and skips when that data is absent.
diminish_add_test(test_eval SOURCES test_eval.cpp LABELS unit)
target_link_libraries(test_eval PRIVATE diminish_eval)

# The sequence files of `diminish eval` / `bench reloc` (tools/diminish/eval_sequence.h), and the
# two commands run through the CLI on a small real sequence file (skips without the shared data).
diminish_add_test(test_sequence_file SOURCES test_sequence_file.cpp LABELS unit)
target_link_libraries(test_sequence_file PRIVATE diminish_eval_sequence nlohmann_json::nlohmann_json)
add_dependencies(test_sequence_file diminish)
