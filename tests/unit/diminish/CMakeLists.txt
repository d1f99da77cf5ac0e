# Diminish mode (paper sections 4 and 5): tracking by synthesis and relocalization, ROIs and
# compositing, photometric registration, the whole loop. Tests that draw with GL exit 77 (SKIP)
# when no EGL display works; "gpu" is this directory's label (see tests/unit/render/CMakeLists.txt).
set_property(DIRECTORY PROPERTY LABELS gpu)
# Tracking by synthesis, relocalization and the mesh z-buffer, on the real ViSP cube video.
diminish_add_test(test_tracking SOURCES test_tracking.cpp LABELS unit)
target_link_libraries(test_tracking PRIVATE diminish_dr diminish_eval diminish_hal_gpu)
# Relocalization from scratch far from the keyframes, on the Middlebury stills (templeRing, dino):
# blocks of 6 views held out, the model built offline from the rest (no GL).
diminish_add_test(test_relocalization_stills SOURCES test_relocalization_stills.cpp LABELS unit)
target_link_libraries(test_relocalization_stills PRIVATE diminish_dr)
# ROI cylinders, scene up, region blending across the border and photometric registration
# (algo/diminish/roi.h, scene_up.h, compositor.h, photometric_registration.h) and EPnP + RANSAC
# (pnp_ransac.h), on the CPU; the scene-up tests also capture the ViSP cube video and build templeRing offline.
diminish_add_test(test_roi SOURCES test_roi.cpp test_photometric.cpp test_pnp_ransac.cpp LABELS unit)
target_link_libraries(test_roi PRIVATE diminish_dr diminish_synth)
# The photometric loop through the GPU renderer (IbrRenderer::setColourRatios), then the composite.
diminish_add_test(test_roi_gpu SOURCES test_photometric_gpu.cpp LABELS unit)
target_link_libraries(test_roi_gpu PRIVATE diminish_dr diminish_hal_gpu)
# The whole loop on the real ViSP cube video: a pasted box removed, and the fail-safes.
diminish_add_test(test_diminish_pipeline SOURCES test_diminish_pipeline.cpp LABELS unit)
target_link_libraries(test_diminish_pipeline PRIVATE diminish_dr diminish_eval diminish_hal_gpu diminish_hal diminish_config
                      diminish_config_mapping)  # writeWholeModel, for tests/unit/support/model_cache.h
# `diminish run` as README command (1) runs it, and its errors.
diminish_add_test(test_run_cli SOURCES test_run_cli.cpp LABELS unit)
target_link_libraries(test_run_cli PRIVATE nlohmann_json::nlohmann_json)
add_dependencies(test_run_cli diminish)
# `diminish bench run`, made small: a row per size and model, each diminish row diminishing.
diminish_add_test(test_bench_run_cli SOURCES test_bench_run_cli.cpp LABELS unit)
add_dependencies(test_bench_run_cli diminish)
# The frame path allocates nothing in the steady state: counted by a malloc that counts, which
# sanitizer builds cannot take (they replace malloc themselves).
if(NOT DIMINISH_SANITIZE)
  diminish_add_test(test_frame_path_allocations SOURCES test_frame_path_allocations.cpp ../support/counting_allocator.cpp
    LABELS unit)
  target_link_libraries(test_frame_path_allocations PRIVATE diminish_dr diminish_hal_gpu diminish_config_mapping)
  set_target_properties(test_frame_path_allocations PROPERTIES ENABLE_EXPORTS ON)  # named call stacks
endif()
# Models of cameras that do not move (issue 20): a still camera's on the ViSP cube's still part (a
# patch removed, a knocked camera), a rotation-only one of a synthetic pan.
diminish_add_test(test_still_camera_diminish SOURCES test_still_camera_diminish.cpp LABELS unit)
target_link_libraries(test_still_camera_diminish PRIVATE diminish_dr diminish_eval diminish_hal_gpu diminish_capture diminish_synth)
