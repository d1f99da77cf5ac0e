#!/usr/bin/env bash
# README command (1): set up, build, and run the main job on the built-in default: the real ViSP
# "cube" camera sequence from Debian's visp-images-data, replayed headless through the pipeline.
# Pre-observation builds a T-3DM on frames 0-55; a synthetic textured box is pasted into frames
# 56-79 at a fixed place in the scene (the recording has no object to remove), and the diminish
# loop removes it. Out come the output frames, a side-by-side picture and video (input, output,
# untouched frame), per-frame poses and timings, and the model.
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup-debian.sh
bash tools/build.sh
SEQUENCE=/usr/share/visp-images-data/ViSP-images/cube
INTRINSICS=config/demo/visp-cube-intrinsics.txt
OUT=out/demo
rm -rf "$OUT"
mkdir -p "$OUT"
build/bin/diminish run "$SEQUENCE" --intrinsics "$INTRINSICS" --capture 0:56 --range 56:80 \
  --paste-box 270,200,70,90 --save-model "$OUT/cube.t3dm" --video --quiet -o "$OUT"
build/bin/diminish model verify "$OUT/cube.t3dm"
build/bin/diminish model info "$OUT/cube.t3dm"
build/bin/diminish model export "$OUT/cube.t3dm" --ply "$OUT/cube.ply"
echo "demo: open $OUT/side_by_side.png and $OUT/side_by_side.avi (input | diminished | untouched);"
echo "      frames in $OUT/output/, masks in $OUT/mask/, poses and timings in $OUT/frames.csv, model $OUT/cube.t3dm"
