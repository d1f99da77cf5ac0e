# hal/: cameras, buttons, GPU contexts and outputs. It knows no vision; only algo/core types cross.
add_library(diminish_hal STATIC
  camera/camera_source.cpp
  camera/datasets/text_parsing.cpp
  camera/datasets/image_directory.cpp
  camera/datasets/middlebury.cpp
  camera/datasets/nerf.cpp
  camera/datasets/colmap_text.cpp
  camera/datasets/tum.cpp
  camera/datasets/visp_xml.cpp
  camera/replay/replay_source.cpp
  camera/replay/open_replay_source.cpp
)
target_link_libraries(diminish_hal PUBLIC diminish_algo PRIVATE nlohmann_json::nlohmann_json)

# Camera and output factories (spec strings -> backends) and the file/null outputs; the device
# backends below only where the build has them (build_config.h says which). hal/common/: what
# several backends share (pixel conversions, and the header-only xioctl, errnoText, monotonicNowNs).
target_sources(diminish_hal PRIVATE
  camera/open_camera_source.cpp
  common/pixel_conversion.cpp
  output/open_frame_sink.cpp
  output/file/file_sinks.cpp
)
if(DIMINISH_WITH_V4L2)
  target_sources(diminish_hal PRIVATE camera/v4l2/v4l2_source.cpp output/v4l2/v4l2_output_sink.cpp)
endif()
if(DIMINISH_WITH_LIBCAMERA)
  target_sources(diminish_hal PRIVATE camera/libcamera/open_libcamera_source.cpp)  # libcamera capture
endif()
if(DIMINISH_WITH_KMS)
  # KMS kiosk output: the sink, and its display, flip and drawing parts.
  target_sources(diminish_hal PRIVATE output/kms/open_kms_sink.cpp output/kms/kms_device.cpp output/kms/kms_flip.cpp
                                      output/kms/kms_drawing.cpp)
endif()

# hal/gpu/: the OpenGL ES 3 context through EGL (GBM, EGL device, surfaceless). Its own library so
# that only what renders links EGL and GLES.
if(NOT EGL_FOUND OR NOT GLESV2_FOUND)
  message(FATAL_ERROR "pkg-config found no egl / glesv2: install libegl-dev libgles-dev (tools/setup-debian.sh)")
endif()
add_library(diminish_hal_gpu STATIC gpu/gpu_context.cpp)
# diminish_algo for core/result.h only (GpuContext::create returns a Result).
target_link_libraries(diminish_hal_gpu PUBLIC diminish_algo PRIVATE PkgConfig::EGL PkgConfig::GLESV2)
if(DIMINISH_WITH_KMS)
  target_link_libraries(diminish_hal_gpu PRIVATE PkgConfig::GBM PkgConfig::LIBDRM)
endif()

# hal/gpio/: buttons and the status LED (press classification is plain code; the gpiod backend
# is built when libgpiod is found, with its v2 API when pkg-config reports >= 2).
target_sources(diminish_hal PRIVATE gpio/press_classifier.cpp gpio/open_button_source.cpp)
if(DIMINISH_WITH_GPIOD)
  target_sources(diminish_hal PRIVATE gpio/gpiod/gpiod_button_source.cpp)
  target_link_libraries(diminish_hal PRIVATE PkgConfig::LIBGPIOD)
  if(LIBGPIOD_VERSION VERSION_GREATER_EQUAL 2)
    set_source_files_properties(gpio/gpiod/gpiod_button_source.cpp PROPERTIES COMPILE_DEFINITIONS DIMINISH_GPIOD_V2=1)
  else()
    set_source_files_properties(gpio/gpiod/gpiod_button_source.cpp PROPERTIES COMPILE_DEFINITIONS DIMINISH_GPIOD_V2=0)
  endif()
endif()

# hal/output/kms/: the KMS kiosk output (open_kms_sink.cpp, listed above) draws with GLES through
# hal/gpu's GBM context; its spec parser is built either way.
target_sources(diminish_hal PRIVATE output/kms/kms_spec.cpp)
if(DIMINISH_WITH_KMS)
  target_link_libraries(diminish_hal PRIVATE diminish_hal_gpu PkgConfig::LIBDRM PkgConfig::GBM PkgConfig::EGL PkgConfig::GLESV2)
endif()

# hal/camera/libcamera/: the libcamera backend (open_libcamera_source.cpp, listed above).
if(DIMINISH_WITH_LIBCAMERA)
  target_link_libraries(diminish_hal PRIVATE PkgConfig::LIBCAMERA)
endif()
