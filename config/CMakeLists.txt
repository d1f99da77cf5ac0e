# config/: the settings schema (code) and the documented default file (diminish.toml).
add_library(diminish_config STATIC settings.cpp)
target_link_libraries(diminish_config PUBLIC diminish_algo PRIVATE PkgConfig::TOMLPLUSPLUS)  # its sections are algo/ option types

# Settings mapped onto the algo/ option structs, the GL context, whole-model writes: what
# tools/diminish and daemon/ share (neither includes the other).
add_library(diminish_config_mapping STATIC option_mapping.cpp)
target_link_libraries(diminish_config_mapping PUBLIC diminish_config diminish_dr diminish_hal_gpu diminish_algo)
