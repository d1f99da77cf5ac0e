# cmake -DSOURCE_DIR=<repo> -P check_gl_headers.cmake: fails, listing the offenders, when a header
# under algo/, config/, daemon/, tools/ or hal/ includes a GL or EGL header, or when a file outside
# algo/render and tests/unit/render includes one of algo/render's private headers. GL stays in
# .cpp files (algo/render, hal/gpu, hal/output/kms) and in the private headers listed here.
cmake_minimum_required(VERSION 3.20)
if(NOT SOURCE_DIR)
  message(FATAL_ERROR "usage: cmake -DSOURCE_DIR=<repository root> -P check_gl_headers.cmake")
endif()
set(private_headers algo/render/gl_objects.h algo/render/keyframe_layer_cache.h)
set(private_regex "\"([^\"]*/)?(gl_objects|keyframe_layer_cache)\\.h\"")
set(gl_regex "^[ \t]*#[ \t]*include[ \t]*[<\"](GLES[0-9]*/|EGL/|GL/)")

set(offenders "")
file(GLOB_RECURSE headers RELATIVE "${SOURCE_DIR}" "${SOURCE_DIR}/algo/*.h" "${SOURCE_DIR}/algo/*.hpp"
     "${SOURCE_DIR}/config/*.h" "${SOURCE_DIR}/daemon/*.h" "${SOURCE_DIR}/tools/*.h" "${SOURCE_DIR}/tools/*.hpp"
     "${SOURCE_DIR}/hal/*.h" "${SOURCE_DIR}/hal/*.hpp")
if(NOT headers)
  message(FATAL_ERROR "no headers found under ${SOURCE_DIR}: wrong SOURCE_DIR?")
endif()
foreach(header IN LISTS headers)
  if(header IN_LIST private_headers)
    continue()
  endif()
  file(STRINGS "${SOURCE_DIR}/${header}" lines REGEX "${gl_regex}")
  foreach(line IN LISTS lines)
    list(APPEND offenders "${header}: ${line}")
  endforeach()
endforeach()

file(GLOB_RECURSE sources RELATIVE "${SOURCE_DIR}" "${SOURCE_DIR}/algo/*.h" "${SOURCE_DIR}/algo/*.cpp"
     "${SOURCE_DIR}/config/*.h" "${SOURCE_DIR}/config/*.cpp" "${SOURCE_DIR}/daemon/*.h" "${SOURCE_DIR}/daemon/*.cpp"
     "${SOURCE_DIR}/tools/*.h" "${SOURCE_DIR}/tools/*.cpp" "${SOURCE_DIR}/hal/*.h" "${SOURCE_DIR}/hal/*.cpp"
     "${SOURCE_DIR}/tests/*.h" "${SOURCE_DIR}/tests/*.cpp")
foreach(source IN LISTS sources)
  if(source MATCHES "^(algo/render|tests/unit/render)/")
    continue()
  endif()
  file(STRINGS "${SOURCE_DIR}/${source}" lines REGEX "^[ \t]*#[ \t]*include[ \t]*${private_regex}")
  foreach(line IN LISTS lines)
    list(APPEND offenders "${source}: ${line} (private to algo/render)")
  endforeach()
endforeach()

if(offenders)
  list(JOIN offenders "\n  " listed)
  message(FATAL_ERROR "GL outside algo/render's private headers:\n  ${listed}")
endif()
list(LENGTH headers count)
message(STATUS "${count} headers checked: none includes GL or EGL outside algo/render's private headers")
