# algo/: the vision and rendering library. It knows no hardware: no hal/ header is included here.
add_library(diminish_algo STATIC
  core/camera_intrinsics.cpp
  core/pose.cpp
  core/atomic_file.cpp
  core/frame_range.cpp
  core/allocator_tuning.cpp
  core/box_filter.cpp
  core/square_morphology.cpp
  core/sobel_products.cpp
  core/pyramid_filters.cpp
  core/subpixel_corners.cpp
  core/remap_bilinear.cpp
  core/lucas_kanade.cpp
  core/background_job.cpp
  core/pnp_ransac.cpp
  model/triangle_fans.cpp
  model/image_codec.cpp
  model/model_schema.cpp
  model/model_store.cpp
  model/model_export.cpp
)
# Their per-row loops are written for the vectorizer (pmaxub / pminub, the box sums' column
# updates), which -O2 leaves scalar. Element-wise loops: no reordering of sums, the same results.
set_source_files_properties(core/square_morphology.cpp core/box_filter.cpp core/sobel_products.cpp core/pyramid_filters.cpp
  core/remap_bilinear.cpp core/lucas_kanade.cpp PROPERTIES COMPILE_OPTIONS "-O3")
target_link_libraries(diminish_algo PUBLIC Eigen3::Eigen ${OpenCV_LIBS} PRIVATE PkgConfig::SQLITE3 Threads::Threads)
target_include_directories(diminish_algo SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})

# ---- Pre-observation (paper 3.1-3.3): bootstrap, meshing, tracking, keyframes, map growth,
# bundle adjustment, offline builds from posed images; and trajectory evaluation. ----
find_package(Ceres REQUIRED)
add_library(diminish_capture STATIC
  capture/feature_tracking.cpp
  capture/two_view_geometry.cpp
  capture/bootstrapper.cpp
  capture/still_camera.cpp
  capture/rotation_sweep.cpp
  capture/mesh_builder.cpp
  capture/map_growth.cpp
  capture/capture_session.cpp
  capture/bundle_adjustment.cpp
  capture/local_adjustment.cpp
  capture/spare_image.cpp
  capture/offline_build.cpp
)
target_link_libraries(diminish_capture PUBLIC diminish_algo PRIVATE Ceres::ceres)

# algo/render/: the GPU image-based renderer (section 3.4). It draws with OpenGL ES 3 in the
# caller's current context; it never includes EGL or a hal/ header (hal/gpu makes the context).
if(NOT GLESV2_FOUND)
  message(FATAL_ERROR "pkg-config found no glesv2: install libgles-dev (tools/setup-debian.sh)")
endif()
add_library(diminish_render STATIC
  render/blend_weights.cpp
  render/fan_camera_selector.cpp
  render/gl_objects.cpp
  render/ibr_renderer.cpp
  render/ibr_shaders.cpp
  render/keyframe_layer_cache.cpp
  render/synthetic_model.cpp
)
target_link_libraries(diminish_render PUBLIC diminish_algo PkgConfig::GLESV2 Threads::Threads)

# ---- Diminish mode (paper sections 4 and 5), algo/diminish/: geometric registration (4.1:
# relocalization against the keyframes, tracking by synthesis, the CPU mesh z-buffer it needs),
# ROI cylinders and the scene's up axis, region blending across the border (4.2), photometric
# registration (5), and the loop that joins them (diminish_pipeline.h). ----
add_library(diminish_dr STATIC
  diminish/mesh_depth.cpp
  diminish/synthesis_tracker.cpp
  diminish/relocalizer.cpp
  diminish/scene_up.cpp
  diminish/roi.cpp
  diminish/compositor.cpp
  diminish/photometric_registration.cpp
  diminish/diminish_pipeline.cpp
)
target_link_libraries(diminish_dr PUBLIC diminish_capture diminish_render)

# ---- algo/eval/: what `diminish eval` scores with: trajectory alignment and ATE, occluders (a
# box stood on the scene's plane where the mesh covers it, through diminish_dr), simulated
# lighting, metrics. ----
add_library(diminish_eval STATIC
  eval/trajectory.cpp
  eval/occluder.cpp
  eval/box_placement.cpp
  eval/lighting.cpp
  eval/dr_metrics.cpp
)
target_link_libraries(diminish_eval PUBLIC diminish_algo opencv_photo PRIVATE diminish_dr)

# ---- Camera calibration, algo/calib/ (docs/calibration.md): board detection (chessboard, ChArUco,
# circle grids), view selection, calibrateCamera with a quality report, the calibration store. ----
add_library(diminish_calib STATIC
  calib/calibration_pattern.cpp
  calib/view_selection.cpp
  calib/calibration.cpp
  calib/calibration_session.cpp
  calib/calibration_store.cpp
)
target_link_libraries(diminish_calib PUBLIC diminish_algo opencv_aruco PRIVATE nlohmann_json::nlohmann_json)
