# diminishctl: the command-line client of diminishd's control socket (docs/protocol.md).
add_executable(diminishctl main.cpp)
target_link_libraries(diminishctl PRIVATE CLI11::CLI11 nlohmann_json::nlohmann_json)
target_link_libraries(diminishctl PRIVATE diminish_protocol)
