cmake_minimum_required(VERSION 3.25)
project(diminish VERSION 0.1.0 DESCRIPTION "Pre-observation-based diminished reality appliance" LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
add_compile_options(-Wall -Wextra -Wno-unused-parameter)

# Build time (docs/reliability.md, "CI time"). RelWithDebInfo keeps line tables only (-g1):
# backtraces, perf and sanitizer reports still name the function and line; debuggers lose the
# variables. The -O2 code is the same; full -g took tools/diminish/cmd_run.cpp 19.3 s against 14.1.
option(DIMINISH_FULL_DEBUG_INFO "RelWithDebInfo with full -g instead of line tables (-g1)" OFF)
if(NOT DIMINISH_FULL_DEBUG_INFO)
  set(CMAKE_C_FLAGS_RELWITHDEBINFO "-O2 -g1 -DNDEBUG")
  set(CMAKE_CXX_FLAGS_RELWITHDEBINFO "-O2 -g1 -DNDEBUG")
endif()
# mold, where installed (tools/setup-debian.sh installs it), links ~4x faster than GNU ld.
option(DIMINISH_USE_MOLD "Link with mold when it is installed" ON)
if(DIMINISH_USE_MOLD)
  include(CheckLinkerFlag)
  check_linker_flag(CXX "-fuse-ld=mold" DIMINISH_HAVE_MOLD)
  if(DIMINISH_HAVE_MOLD)
    add_link_options(-fuse-ld=mold)
  endif()
endif()

# Sanitizer builds (docs/reliability.md): DIMINISH_SANITIZE=address,undefined or thread puts the
# sanitizers into every target; DIMINISH_FUZZ (clang) adds libFuzzer's coverage to every target
# and builds tests/fuzz. tools/sanitize.sh and tools/fuzz.sh configure their own build folders.
set(DIMINISH_SANITIZE "" CACHE STRING "Sanitizers for every target (address,undefined or thread; empty: none)")
option(DIMINISH_FUZZ "Build the libFuzzer targets (tests/fuzz); needs clang" OFF)
if(DIMINISH_SANITIZE)
  add_compile_options(-fsanitize=${DIMINISH_SANITIZE} -fno-sanitize-recover=all -fno-omit-frame-pointer)
  add_link_options(-fsanitize=${DIMINISH_SANITIZE})
endif()
if(DIMINISH_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "DIMINISH_FUZZ needs clang (CMAKE_CXX_COMPILER=clang++-16; tools/fuzz.sh sets it)")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()

# Where the team's shared data lives (../shared beside the clone); tests that need it skip without it.
set(DIMINISH_SHARED_DIR "${CMAKE_SOURCE_DIR}/../shared" CACHE PATH "The team's shared/ folder")
set(DIMINISH_VISP_IMAGES_DIR "/usr/share/visp-images-data/ViSP-images" CACHE PATH "Debian visp-images-data")

find_package(PkgConfig REQUIRED)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs videoio calib3d features2d video photo aruco)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 REQUIRED)
pkg_check_modules(SQLITE3 REQUIRED IMPORTED_TARGET sqlite3)
pkg_check_modules(TOMLPLUSPLUS REQUIRED IMPORTED_TARGET tomlplusplus)
find_package(Threads REQUIRED)

include(cmake/Backends.cmake)

# One include root for every target: the repository, so that an include names the file's own path
# ("algo/render/ibr_renderer.h", "hal/camera/camera_source.h"), and the build folder for the
# generated headers ("generated/build_config.h").
include_directories(${CMAKE_SOURCE_DIR} ${CMAKE_BINARY_DIR})

configure_file(cmake/build_config.h.in ${CMAKE_BINARY_DIR}/generated/build_config.h @ONLY)

enable_testing()
find_package(GTest REQUIRED)

add_subdirectory(config)
add_subdirectory(algo)
add_subdirectory(hal)
add_subdirectory(tools)
add_subdirectory(daemon)
add_subdirectory(tests)
if(DIMINISH_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
# The ThreadSanitizer build: the programs tools/sanitize.sh thread runs get OpenCV's loops on the
# calling thread (tests/sanitizers/opencv_serial.cpp says why).
if(DIMINISH_SANITIZE MATCHES "thread")
  add_library(diminish_opencv_serial OBJECT tests/sanitizers/opencv_serial.cpp)
  target_include_directories(diminish_opencv_serial PRIVATE ${OpenCV_INCLUDE_DIRS})
  foreach(program diminishd diminish diminish_occluded_sequence test_daemon_integration test_render_gpu
                  test_diminish_pipeline)
    target_sources(${program} PRIVATE $<TARGET_OBJECTS:diminish_opencv_serial>)
  endforeach()
endif()

# cmake --install layout, systemd units, Debian package (docs/install.md).
include(cmake/Install.cmake)
include(cmake/Packaging.cmake)
