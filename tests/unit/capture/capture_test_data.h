// Shared-data sequences for the capture tests: images, intrinsics, reference trajectories.
#pragma once

#include <chrono>
#include <thread>

#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include <Eigen/Geometry>
#include <opencv2/imgcodecs.hpp>

#include "algo/capture/capture_session.h"
#include "algo/core/camera_intrinsics.h"
#include "algo/eval/trajectory.h"
#include "tests/unit/support/shared_data.h"

namespace diminish::test {

struct Sequence {
  std::vector<std::filesystem::path> images;
  CameraIntrinsics intrinsics;
  std::map<int64_t, Eigen::Vector3d> reference_centres;  // frame index -> camera centre
};

inline std::vector<std::filesystem::path> imagesIn(const std::filesystem::path& dir, const std::string& extension) {
  std::vector<std::filesystem::path> files;
  if (!std::filesystem::is_directory(dir)) return files;
  for (const auto& entry : std::filesystem::directory_iterator(dir))
    if (entry.path().extension() == extension) files.push_back(entry.path());
  std::sort(files.begin(), files.end());
  return files;
}

// colmap/reference-poses.txt: `index tx ty tz qx qy qz qw`, camera-to-world.
inline std::map<int64_t, Eigen::Vector3d> readReferenceCentres(const std::filesystem::path& file) {
  std::map<int64_t, Eigen::Vector3d> centres;
  std::ifstream in(file);
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream s(line);
    double index, tx, ty, tz;
    if (s >> index >> tx >> ty >> tz) centres[int64_t(index)] = Eigen::Vector3d(tx, ty, tz);
  }
  return centres;
}

inline Sequence vispCubeMoving() {
  Sequence s;
  s.images = imagesIn(sharedData("visp-cube-moving/images"), ".png");
  s.intrinsics = CameraIntrinsics::pinhole(384, 288, 595.4824758878633, 595.4824758878633, 192, 144);
  s.intrinsics.distortion[0] = -0.097679614601164172;
  s.reference_centres = readReferenceCentres(sharedData("visp-cube-moving/colmap/reference-poses.txt"));
  return s;
}

inline Sequence kitti07() {
  Sequence s;
  s.images = imagesIn(sharedData("kitti07/image_0"), ".png");
  s.intrinsics = CameraIntrinsics::pinhole(1226, 370, 707.0912, 707.0912, 601.8873, 183.1104);
  s.reference_centres = readReferenceCentres(sharedData("kitti07/colmap/reference-poses.txt"));
  return s;
}

inline Sequence mbtCube() {
  Sequence s;
  s.images = imagesIn(std::string(DIMINISH_VISP_IMAGES_DIR) + "/mbt/cube", ".pgm");
  s.intrinsics = CameraIntrinsics::pinhole(640, 480, 547.7367575, 542.0744058, 338.7036994, 234.5083345);
  return s;
}

struct LiveRun {
  std::vector<CaptureProgress> progress;
  CaptureSummary summary;
  double seconds_tracking = 0;
};

// Feeds frames [0, end) (all when end < 0), then finish() unless `finish` is false.
// `frame_gap`: a pause before each frame, as between a camera's frames (work on the session's
// worker then overlaps it, as live).
inline LiveRun runLive(CaptureSession& session, const Sequence& seq, int end = -1, bool finish = true,
                       std::chrono::milliseconds frame_gap = std::chrono::milliseconds(0)) {
  LiveRun run;
  const int n = end < 0 ? int(seq.images.size()) : std::min(end, int(seq.images.size()));
  for (int i = 0; i < n; ++i) {
    if (frame_gap.count() > 0) std::this_thread::sleep_for(frame_gap);
    ImageFrame frame;
    frame.image = cv::imread(seq.images[i].string(), cv::IMREAD_UNCHANGED);
    frame.sequence = uint64_t(i);
    frame.source_index = i;
    frame.timestamp_ns = int64_t(i) * 33'333'333;
    run.progress.push_back(session.feed(frame));
  }
  if (finish) run.summary = session.finish();
  return run;
}

inline eval::TrajectoryError trajectoryError(const std::vector<TrackedPose>& trajectory,
                                             const std::map<int64_t, Eigen::Vector3d>& reference) {
  std::vector<Eigen::Vector3d> est, ref;
  for (const auto& p : trajectory) {
    const auto it = reference.find(p.frame_index);
    if (it == reference.end()) continue;
    est.push_back(p.pose.cameraCentre());
    ref.push_back(it->second);
  }
  return eval::absoluteTrajectoryError(est, ref);
}

}  // namespace diminish::test
