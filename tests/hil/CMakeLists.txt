# Hardware-in-the-loop tests: real kernel drivers (vivid, v4l2loopback, vimc, gpio-sim, vkms) in
# Debian's own kernel under QEMU, label `hil`. See docs/hil.md. The first run prepares the kernel
# and builds the modules under ${CMAKE_BINARY_DIR}/hil (minutes, once); a test skips (77) only
# when QEMU itself cannot run.
set(DIMINISH_HIL_DIR "${CMAKE_BINARY_DIR}/hil" CACHE PATH "Cache of the HIL kernel, modules and run folders")

# Preparation as its own test, so that parallel HIL tests wait for one download and build.
add_test(NAME hil_prepare COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/prepare.sh ${DIMINISH_HIL_DIR})
set_tests_properties(hil_prepare PROPERTIES LABELS hil TIMEOUT 1200 FIXTURES_SETUP hil_kernel)

# diminish_add_hil_test(NAME SCRIPT [ARGS a...] [TIMEOUT s] [DEPENDS targets...]): boots the guest
# once and runs tests/hil/guest/SCRIPT in it.
function(diminish_add_hil_test name script)
  cmake_parse_arguments(ARG "" "TIMEOUT" "ARGS;DEPENDS" ${ARGN})
  if(NOT ARG_TIMEOUT)
    set(ARG_TIMEOUT 600)
  endif()
  math(EXPR guest_timeout "${ARG_TIMEOUT} - 30")  # the harness reports a hung guest before CTest kills it
  add_test(NAME ${name}
    COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/run-guest.sh ${CMAKE_CURRENT_SOURCE_DIR}/guest/${script} ${ARG_ARGS})
  set_tests_properties(${name} PROPERTIES LABELS hil TIMEOUT ${ARG_TIMEOUT} SKIP_RETURN_CODE 77
    FIXTURES_REQUIRED hil_kernel RESOURCE_LOCK hil_qemu
    ENVIRONMENT "HIL_BUILD_DIR=${CMAKE_BINARY_DIR};HIL_DIR=${DIMINISH_HIL_DIR};HIL_TIMEOUT=${guest_timeout}")
endfunction()

if(DIMINISH_WITH_V4L2)
  add_executable(hil_v4l2_check hil_v4l2_check.cpp)
  target_link_libraries(hil_v4l2_check PRIVATE diminish_hal)
  set_target_properties(hil_v4l2_check PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  diminish_add_hil_test(hil_v4l2 v4l2.sh TIMEOUT 600)
endif()

# Buttons (gpio-sim), the KMS output (vkms) and the libcamera backend (vimc): hb's checks.
function(diminish_add_hil_check name)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE diminish_hal)
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
endfunction()
if(DIMINISH_WITH_GPIOD)
  diminish_add_hil_check(hil_gpio_check)
  diminish_add_hil_test(hil_gpio gpio.sh TIMEOUT 300)
endif()
if(DIMINISH_WITH_KMS)
  diminish_add_hil_check(hil_kms_check)
  # The writeback read-back is test code: it reads the sink's scan-out through kms_test_hook.h.
  target_sources(hil_kms_check PRIVATE kms_writeback.cpp)
  target_link_libraries(hil_kms_check PRIVATE PkgConfig::LIBDRM)
  diminish_add_hil_test(hil_kms kms.sh TIMEOUT 400)
endif()
if(DIMINISH_WITH_LIBCAMERA)
  diminish_add_hil_check(hil_libcamera_check)
  diminish_add_hil_test(hil_libcamera libcamera.sh TIMEOUT 400)
endif()
