diminish_add_test(test_core SOURCES core/test_camera_intrinsics.cpp core/test_pose.cpp core/test_result_and_range.cpp core/test_allocator_tuning.cpp core/test_box_filter.cpp core/test_sobel_products.cpp core/test_subpixel_corners.cpp core/test_remap_bilinear.cpp core/test_square_morphology.cpp core/test_background_job.cpp model/test_triangle_fans.cpp
  LABELS unit)
diminish_add_test(test_config SOURCES config/test_settings.cpp LABELS unit)
diminish_add_test(test_synth SOURCES synth/test_synthetic_scene.cpp LABELS unit)
target_link_libraries(test_synth PRIVATE diminish_synth)
diminish_add_test(test_capture_live SOURCES capture/test_capture_live.cpp LABELS data)
target_link_libraries(test_capture_live PRIVATE diminish_capture diminish_eval)
diminish_add_test(test_hal_datasets SOURCES hal/test_datasets.cpp hal/test_dataset_geometry.cpp hal/test_colmap_roundtrip.cpp LABELS unit)
target_compile_definitions(test_hal_datasets PRIVATE DIMINISH_DATASET_FIXTURES="${PROJECT_SOURCE_DIR}/tests/fixtures/datasets")
# The T-3DM store: a writer killed mid-append (model_kill_writer), the diminish CLI, checked-in fixtures.
add_executable(model_kill_writer model/kill_writer.cpp)
target_link_libraries(model_kill_writer PRIVATE diminish_algo)
set_target_properties(model_kill_writer PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
diminish_add_test(test_model SOURCES model/test_image_codec.cpp model/test_model_store.cpp model/test_model_corrupt.cpp
  model/test_model_migration.cpp model/test_model_export.cpp model/test_model_kill.cpp model/test_model_cli.cpp LABELS unit)
target_link_libraries(test_model PRIVATE PkgConfig::SQLITE3 nlohmann_json::nlohmann_json)
target_compile_definitions(test_model PRIVATE DIMINISH_MODEL_FIXTURES="${CMAKE_SOURCE_DIR}/tests/fixtures/model"
  DIMINISH_KILL_WRITER="$<TARGET_FILE:model_kill_writer>")
add_dependencies(test_model model_kill_writer diminish)
# The GPU image-based renderer (algo/render, hal/gpu): weights and camera selection here (no GPU),
# the renderer through EGL in render/ (labelled unit and gpu).
diminish_add_test(test_render SOURCES render/test_blend_weights.cpp LABELS unit)
target_link_libraries(test_render PRIVATE diminish_render)
add_subdirectory(render)
# GL stays inside algo/render (its .cpp files and private headers), hal/gpu and hal/output/kms:
# no other header includes GLES or EGL, no file outside algo/render includes its private headers.
add_test(NAME check_gl_headers COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR}
  -P ${CMAKE_CURRENT_SOURCE_DIR}/check_gl_headers.cmake)
set_tests_properties(check_gl_headers PROPERTIES LABELS unit)
diminish_add_test(test_hal_replay SOURCES hal/test_replay.cpp hal/test_replay_cli.cpp LABELS unit)
target_compile_definitions(test_hal_replay PRIVATE DIMINISH_DATASET_FIXTURES="${PROJECT_SOURCE_DIR}/tests/fixtures/datasets")
add_dependencies(test_hal_replay diminish)
diminish_add_test(test_capture_offline SOURCES capture/test_capture_offline.cpp LABELS data)
target_link_libraries(test_capture_offline PRIVATE diminish_capture diminish_eval)
diminish_add_test(test_capture_unit SOURCES capture/test_capture_unit.cpp capture/test_lk_pyramid.cpp LABELS unit)
target_link_libraries(test_capture_unit PRIVATE diminish_capture diminish_eval)
diminish_add_test(test_capture_synthetic SOURCES capture/test_capture_synthetic.cpp LABELS unit)
target_link_libraries(test_capture_synthetic PRIVATE diminish_capture diminish_eval diminish_synth)
# Still cameras (issue 20): the monitor, the median, the model, on the ViSP cube's still part.
diminish_add_test(test_still_camera SOURCES capture/test_still_camera.cpp LABELS unit)
target_link_libraries(test_still_camera PRIVATE diminish_capture diminish_eval)
# Cameras that only turn (issue 20): the rotation fit and the sweep on the synthetic generator's scene.
diminish_add_test(test_rotation_sweep SOURCES capture/test_rotation_sweep.cpp LABELS unit)
target_link_libraries(test_rotation_sweep PRIVATE diminish_capture diminish_synth)
diminish_add_test(test_capture_cli SOURCES capture/test_capture_cli.cpp LABELS data)
add_dependencies(test_capture_cli diminish)
add_subdirectory(diminish)
add_subdirectory(eval)

# hal/gpio: press classification and the button factory's errors (gpio-sim runs under tests/hil).
diminish_add_test(test_hal_buttons SOURCES hal/test_buttons.cpp LABELS unit)
# Camera calibration (algo/calib): real ViSP grid images, synthetic boards, the store, the CLI.
add_subdirectory(calib)
# hal/ devices without a device: pixel conversions, V4L2 identities, outputs, record / replay-to-v4l2.
diminish_add_test(test_hal_io SOURCES hal/test_pixel_conversion.cpp hal/test_v4l2_backend.cpp hal/test_frame_sinks.cpp LABELS unit)
target_link_libraries(test_hal_io PRIVATE nlohmann_json::nlohmann_json)
target_compile_definitions(test_hal_io PRIVATE DIMINISH_DATASET_FIXTURES="${PROJECT_SOURCE_DIR}/tests/fixtures/datasets")
add_dependencies(test_hal_io diminish)
# hal/output/kms and hal/camera/libcamera without devices: spec parsing and errors (vkms, vimc under tests/hil).
diminish_add_test(test_hal_kms_libcamera SOURCES hal/test_kms_libcamera.cpp LABELS unit)
# daemon/command_table: the one list of commands, checked against docs/protocol.md.
diminish_add_test(test_command_table SOURCES daemon/test_command_table.cpp LABELS unit)
target_link_libraries(test_command_table PRIVATE diminish_protocol)
diminish_add_test(test_request_fields SOURCES daemon/test_request_fields.cpp LABELS unit)
# daemon/worker.h: job order and the idle hook that returns the heap's free pages (docs/reliability.md).
diminish_add_test(test_worker SOURCES daemon/test_worker.cpp LABELS unit)
# daemon/web_server and daemon/preview_feed: the setup page's request handling and preview frames (docs/web.md).
diminish_add_test(test_web_server SOURCES daemon/test_web_server.cpp daemon/test_preview_feed.cpp LABELS unit)
target_link_libraries(test_web_server PRIVATE diminish_web)
target_link_libraries(test_request_fields PRIVATE nlohmann_json::nlohmann_json)
