# The setup page in a real browser (label integration): tests/web/test_page.py starts diminishd
# on the ViSP cube with a pasted box and drives Debian's headless chromium over the DevTools
# protocol (python3-websocket): the preview shows frames, a click where the box stands places
# the ROI, diminish on, and a snapshot taken from the page is scored inside the box. Skips (77)
# only when chromium cannot start or the data is missing, and says which.
add_executable(diminish_masked_psnr masked_psnr.cpp)
target_link_libraries(diminish_masked_psnr PRIVATE ${OpenCV_LIBS})
set_target_properties(diminish_masked_psnr PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
# Debian's own python3, where python3-websocket is installed (a python3 earlier on PATH, such as a
# pyenv shim, would not see it).
find_program(DIMINISH_DEBIAN_PYTHON3 python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(NOT DIMINISH_DEBIAN_PYTHON3)
  set(DIMINISH_DEBIAN_PYTHON3 python3)
endif()
add_test(NAME web_page_in_chromium
         COMMAND ${DIMINISH_DEBIAN_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/test_page.py --bin ${CMAKE_BINARY_DIR}/bin
                 --tests-bin ${CMAKE_BINARY_DIR}/tests --cube ${DIMINISH_VISP_IMAGES_DIR}/cube
                 --intrinsics ${PROJECT_SOURCE_DIR}/config/demo/visp-cube-intrinsics.txt
                 --out ${CMAKE_BINARY_DIR}/web-test)
set_tests_properties(web_page_in_chromium PROPERTIES LABELS integration TIMEOUT 600 SKIP_RETURN_CODE 77)
