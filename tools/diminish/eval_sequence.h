// The recordings `diminish eval` and `diminish bench reloc` measure on, each described by a small
// TOML file (docs/eval.md has the format; config/eval/ holds the four built-in ones), and what both
// commands do with one: load its frames and reference poses, pre-observe on the capture part (the
// live capture of a video range, or the offline build of posed stills) and map the reference
// poses of a held-out block into the model's frame.
//
// The C++ holds no per-dataset table: everything a sequence needs is in its file.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "algo/core/camera_intrinsics.h"
#include "algo/core/pose.h"
#include "algo/core/result.h"
#include "algo/eval/occluder.h"
#include "algo/model/textured_model.h"
#include "config/settings.h"

namespace diminish::tool {

// Frames [begin, end) of a sequence, 0-based source indices.
struct FrameBlock {
  int64_t begin = 0, end = 0;
  bool contains(int64_t i) const { return i >= begin && i < end; }
  bool overlaps(const FrameBlock& o) const { return begin < o.end && o.begin < end; }
  std::string text() const;  // "A:B"
};

struct SequenceFile {
  std::filesystem::path file;  // where it was read from (every error names it)
  std::string name;
  std::string source;                                 // a replay spec (docs/datasets.md), paths resolved
  std::filesystem::path intrinsics_file;              // for sources without calibration: a file ...
  std::optional<CameraIntrinsics> intrinsics;         // ... or a value (width, height 0: from the images)
  std::filesystem::path reference;                    // a trajectory file; empty: the dataset's own poses
  std::filesystem::path points;                       // COLMAP points3D.txt in the reference frame; may be empty
  bool posed_stills = false;                          // offline build from the reference poses
  FrameBlock capture;                                 // video: the frames captured live
  std::vector<FrameBlock> held_out;                   // each held out in turn
  double box_width = 0.2;                             // of the image width, at the middle held-out frame
  int max_width = 0;                                  // downscale wider frames; 0: the command's --max-width
};

// What `${name}` expands to in a sequence file's strings (shared, visp: the build's data folders).
using PathVariables = std::map<std::string, std::string>;
PathVariables defaultPathVariables();

// Reads and checks one sequence file: every field's type and value, the blocks (non-empty,
// held-out blocks disjoint from each other and, for video, from the capture). Relative paths are
// relative to the file's folder. A failure names the file and the field.
Result<SequenceFile> readSequenceFile(const std::filesystem::path& file, const PathVariables& variables);

// The built-in sequence files: config/eval/*.toml of the source tree, by name.
std::vector<std::filesystem::path> builtInSequenceFiles();

// What `eval` and `bench reloc` run: the files given, else the built-in ones, of which `names`
// (when any) picks some. Every file is read and checked first; throws std::runtime_error with the
// first bad file's error, or naming a name no sequence has.
std::vector<SequenceFile> selectSequences(const std::vector<std::string>& files, const std::vector<std::string>& names);

// ---- Loading and pre-observing ----

struct SequenceFrame {
  cv::Mat image;                           // as recorded (grey or BGR), possibly downscaled
  std::optional<WorldToCamera> reference;  // in the reference frame
};

struct LoadedSequence {
  SequenceFile spec;
  std::vector<SequenceFrame> frames;
  CameraIntrinsics camera;  // with distortion, after downscaling
};

// Reads every frame and its reference pose; checks that the blocks lie within the sequence, that
// the reference covers the capture (video: at least three capture frames) and every held-out
// frame. Throws std::runtime_error naming the file and what is wrong.
LoadedSequence loadSequence(const SequenceFile& spec, int max_width);

// One held-out block, pre-observed: the model built without it, the block's reference poses in
// the model's frame, and the pasted box.
struct PreparedBlock {
  std::string name;  // "<sequence> <block>"
  std::shared_ptr<const TexturedModel> model;
  CameraIntrinsics camera;
  FrameBlock block;
  std::vector<int64_t> held;              // indices of the held-out frames
  std::vector<WorldToCamera> held_poses;  // reference poses in the model frame
  eval::BoxOccluder box;                  // model frame
  std::string model_note;
};

// Throws std::runtime_error (naming the sequence) when the capture never bootstraps, the offline
// build fails, or no place for the box qualifies.
PreparedBlock prepareBlock(const LoadedSequence& loaded, const FrameBlock& block, const Settings& config);

struct HeldFrame {
  cv::Mat occluded;       // as recorded, with the box pasted (what the system sees)
  cv::Mat truth;          // undistorted, untouched (lit like the input)
  cv::Mat occluded_view;  // undistorted occluded frame (what inpainting gets)
  cv::Mat mask;           // the box in the undistorted view
  double median_depth = 0;  // of the model's surface at the reference pose (model units; 0: none in view)
};
// The held-out frames with the box pasted, lit by the simulated change when `lit` (a gain ramp and
// a moving point light, in the model's frame and units).
std::vector<HeldFrame> makeHeldFrames(const PreparedBlock& p, const LoadedSequence& loaded, bool lit);

}  // namespace diminish::tool
