# The synthetic-sequence generator: its own ray caster, shared by tests and `diminish synth`.
add_library(diminish_synth STATIC synthetic_scene.cpp)
target_link_libraries(diminish_synth PUBLIC diminish_algo)
