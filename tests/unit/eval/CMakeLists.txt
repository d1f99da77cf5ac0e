# `diminish eval`'s scoring primitives (algo/eval): the pasted 3D occluder, simulated lighting,
# the restoration metrics and the OpenCV inpainting baselines. One test runs on the ViSP cube
# with COLMAP reference poses and skips when that data is absent.
diminish_add_test(test_eval SOURCES test_eval.cpp LABELS unit)
target_link_libraries(test_eval PRIVATE diminish_eval)
