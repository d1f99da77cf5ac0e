# config/: the settings schema (code) and the documented default file (diminish.toml).
add_library(diminish_config STATIC settings.cpp)
target_include_directories(diminish_config PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(diminish_config PRIVATE PkgConfig::TOMLPLUSPLUS)
target_include_directories(diminish_config PUBLIC ${CMAKE_SOURCE_DIR}/algo)  # the [capture] section is algo/capture/capture_options.h

# Settings mapped onto the algo/ option structs, the GL context, whole-model writes: what
# tools/diminish and daemon/ share (neither includes the other).
add_library(diminish_config_mapping STATIC option_mapping.cpp)
target_include_directories(diminish_config_mapping PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(diminish_config_mapping PUBLIC diminish_config diminish_dr diminish_hal_gpu diminish_algo)
