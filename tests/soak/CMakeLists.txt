# The daemon's soak (label soak): tools/soak.sh runs diminishd on a looping replay of the ViSP cube
# with a pasted box, drives it through diminishctl (captures, saves, ROI changes, diminish off/on,
# clients coming and going) and samples RSS, fds, threads and latency every 10 s; the header of the
# script says what it checks. soak_short is the 5-minute run (5 min 20 s with its setup, measured);
# `bash tools/soak.sh --minutes 60` is the long one. Skipped (77) only without visp-images-data.
# RUN_SERIAL: the latency check compares the first and the last minute, and other tests sharing
# the cores for part of the run would make them differ for reasons of their own.
add_test(NAME soak_short
         COMMAND bash ${PROJECT_SOURCE_DIR}/tools/soak.sh --minutes 5 --out ${CMAKE_BINARY_DIR}/soak-short
                 --bin ${CMAKE_BINARY_DIR}/bin)
set_tests_properties(soak_short PROPERTIES LABELS soak TIMEOUT 600 SKIP_RETURN_CODE 77 RUN_SERIAL ON
                     ENVIRONMENT "DIMINISH_VISP_IMAGES_DIR=${DIMINISH_VISP_IMAGES_DIR}")
