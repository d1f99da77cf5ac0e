# Calibration: real ViSP grid views, boards rendered through a known camera, the store, the CLI.
diminish_add_test(test_calib SOURCES test_calib_grid36.cpp test_calib_synthetic.cpp test_calib_store.cpp LABELS unit)
target_link_libraries(test_calib PRIVATE diminish_calib diminish_synth)
diminish_add_test(test_calib_cli SOURCES test_calib_cli.cpp LABELS unit)
target_link_libraries(test_calib_cli PRIVATE diminish_calib)
add_dependencies(test_calib_cli diminish)
