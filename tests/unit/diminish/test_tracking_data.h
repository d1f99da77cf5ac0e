// Real data for the tracking tests: the ViSP cube video (Debian visp-images-data, 80 grey frames
// 384x288), its COLMAP intrinsics and reference poses from the shared data, and a T-3DM captured
// from it with CaptureSession (built once per test process).
#pragma once

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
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
#include "algo/core/pose.h"
#include "algo/eval/trajectory.h"
#include "algo/model/textured_model.h"
#include "tests/unit/support/shared_data.h"

namespace diminish::test {

constexpr int64_t kFrameIntervalNs = 33'333'333;  // the timestamps the capture is fed (30 Hz)

inline std::string vispImage(const char* format, int index) {
  char name[256];
  std::snprintf(name, sizeof name, format, index);
  return std::string(DIMINISH_VISP_IMAGES_DIR) + "/" + name;
}

struct CubeVideo {
  std::vector<cv::Mat> frames;  // CV_8UC1, as recorded (distorted)
  CameraIntrinsics intrinsics;  // with COLMAP's k1
  std::map<int64_t, CameraToWorld> reference;  // COLMAP, arbitrary similarity frame
  std::string why_not;          // empty when everything was found
};

// intrinsics.txt: comment lines, then `fx fy cx cy k1`.
inline bool readCubeIntrinsics(const std::string& file, int width, int height, CameraIntrinsics& out) {
  std::ifstream in(file);
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream s(line);
    double fx, fy, cx, cy, k1;
    if (!(s >> fx >> fy >> cx >> cy >> k1)) return false;
    out = CameraIntrinsics::pinhole(width, height, fx, fy, cx, cy);
    out.distortion[0] = k1;
    return true;
  }
  return false;
}

// colmap/reference-poses.txt: `index tx ty tz qx qy qz qw`, camera-to-world.
inline std::map<int64_t, CameraToWorld> readReferencePoses(const std::string& file) {
  std::map<int64_t, CameraToWorld> poses;
  std::ifstream in(file);
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream s(line);
    double index, tx, ty, tz, qx, qy, qz, qw;
    if (!(s >> index >> tx >> ty >> tz >> qx >> qy >> qz >> qw)) continue;
    CameraToWorld pose;
    pose.rotation = Eigen::Quaterniond(qw, qx, qy, qz).normalized().toRotationMatrix();
    pose.translation = Eigen::Vector3d(tx, ty, tz);
    poses[int64_t(index)] = pose;
  }
  return poses;
}

inline CubeVideo loadCubeVideo() {
  CubeVideo video;
  for (int i = 0; i < 80; ++i) {
    cv::Mat frame = cv::imread(vispImage("cube/image.%04d.pgm", i), cv::IMREAD_GRAYSCALE);
    if (frame.empty()) {
      video.why_not = "visp-images-data cube sequence not installed (" + vispImage("cube/image.%04d.pgm", i) + ")";
      return video;
    }
    video.frames.push_back(frame);
  }
  if (!readCubeIntrinsics(sharedData("visp-cube-moving/intrinsics.txt"), 384, 288, video.intrinsics)) {
    video.why_not = "visp-cube-moving/intrinsics.txt not in the shared data";
    return video;
  }
  video.reference = readReferencePoses(sharedData("visp-cube-moving/colmap/reference-poses.txt"));
  if (video.reference.size() < 80) video.why_not = "visp-cube-moving reference poses not in the shared data";
  return video;
}

struct CubeModel {
  CubeVideo video;
  TexturedModel model;
  std::vector<TrackedPose> trajectory;  // the capture's own, in its coordinates before finish()
  // The capture's trajectory moved into the model's frame: finish() adjusts and rescales the
  // keyframes; the similarity fitted between the trajectory and the keyframes at the same frames
  // carries every tracked pose along (index = frame).
  std::map<int64_t, WorldToCamera> trajectory_in_model;
  double alignment_residual = 0;  // RMS keyframe-centre residual of that fit (model units)
  // How far the carried trajectory is from the adjusted keyframes at the same frames, at worst:
  // the capture's own inconsistency (its trajectory is from before the final adjustment).
  double worst_keyframe_rotation_deg = 0, worst_keyframe_centre = 0;
  double build_seconds = 0;
  std::string why_not;
};

inline WorldToCamera transformed(const WorldToCamera& pose, const eval::Similarity& s) {
  // x_new = s R x_old + t  =>  x_cam = R_pose (R^T (x_new - t) / s) + t_pose; the camera frame
  // scales with the world so that its centre maps onto S(centre).
  WorldToCamera out;
  out.rotation = pose.rotation * s.rotation.transpose();
  out.translation = -out.rotation * s.apply(pose.cameraCentre());
  return out;
}

// The similarity that carries the poses `from` onto the poses `to` (same cameras, two frames):
// the rotation from the camera orientations (chordal mean), then scale and translation by least
// squares on the centres. Centres alone would leave the rotation about their line undetermined:
// the keyframes of a short sequence lie close to one.
inline eval::Similarity alignPoses(const std::vector<WorldToCamera>& from, const std::vector<WorldToCamera>& to) {
  eval::Similarity s;
  const size_t n = std::min(from.size(), to.size());
  if (n == 0) return s;
  Eigen::Matrix3d sum = Eigen::Matrix3d::Zero();
  // x_cam = R_from x_old = R_to x_new with x_new = R x_old (+ ...): R = R_to^T R_from.
  for (size_t i = 0; i < n; ++i) sum += to[i].rotation.transpose() * from[i].rotation;
  s.rotation = orthonormalize(sum);
  Eigen::Vector3d mean_from = Eigen::Vector3d::Zero(), mean_to = Eigen::Vector3d::Zero();
  for (size_t i = 0; i < n; ++i) {
    mean_from += s.rotation * from[i].cameraCentre();
    mean_to += to[i].cameraCentre();
  }
  mean_from /= double(n);
  mean_to /= double(n);
  double num = 0, den = 0;
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d a = s.rotation * from[i].cameraCentre() - mean_from, b = to[i].cameraCentre() - mean_to;
    num += a.dot(b);
    den += a.squaredNorm();
  }
  s.scale = den > 0 ? num / den : 1;
  s.translation = mean_to - s.scale * mean_from;
  return s;
}

// The model CaptureSession builds from the cube video's frames [0, end), fed at 30 Hz.
inline TexturedModel captureCubeFrames(const CubeVideo& video, int end) {
  CaptureSession session(video.intrinsics, CaptureOptions{});
  for (int i = 0; i < end && i < int(video.frames.size()); ++i) {
    ImageFrame f;
    f.image = video.frames[size_t(i)];
    f.sequence = uint64_t(i);
    f.timestamp_ns = i * kFrameIntervalNs;
    session.feed(f);
  }
  session.finish();
  return session.model();
}

inline const CubeModel& cubeModel() {
  static CubeModel built = [] {
    CubeModel m;
    m.video = loadCubeVideo();
    if (!m.video.why_not.empty()) {
      m.why_not = m.video.why_not;
      return m;
    }
    const auto start = std::chrono::steady_clock::now();
    CaptureSession session(m.video.intrinsics, CaptureOptions{});
    for (size_t i = 0; i < m.video.frames.size(); ++i) {
      ImageFrame frame;
      frame.image = m.video.frames[i];
      frame.sequence = i;
      frame.source_index = int64_t(i);
      frame.timestamp_ns = int64_t(i) * kFrameIntervalNs;
      session.feed(frame);
    }
    session.finish();
    m.build_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    m.model = session.model();
    m.trajectory = session.trajectory();
    std::map<int64_t, WorldToCamera> tracked;
    for (const TrackedPose& p : m.trajectory) tracked[p.frame_index] = p.pose;
    std::vector<WorldToCamera> from, to;
    for (const Keyframe& kf : m.model.keyframes) {
      const auto it = tracked.find(kf.timestamp_ns / kFrameIntervalNs);
      if (it == tracked.end()) continue;
      from.push_back(it->second);
      to.push_back(kf.pose);
    }
    const eval::Similarity fit = alignPoses(from, to);
    double sum2 = 0;
    for (size_t i = 0; i < from.size(); ++i) {
      const WorldToCamera carried = transformed(from[i], fit);
      const double centre = (carried.cameraCentre() - to[i].cameraCentre()).norm();
      sum2 += centre * centre;
      m.worst_keyframe_centre = std::max(m.worst_keyframe_centre, centre);
      m.worst_keyframe_rotation_deg =
          std::max(m.worst_keyframe_rotation_deg, rotationAngleBetween(carried.rotation, to[i].rotation) * 180 / M_PI);
    }
    m.alignment_residual = from.empty() ? 0 : std::sqrt(sum2 / double(from.size()));
    for (const TrackedPose& p : m.trajectory) m.trajectory_in_model[p.frame_index] = transformed(p.pose, fit);
    if (m.model.keyframes.size() < 5 || m.model.triangles.empty()) m.why_not = "the capture built no usable model";
    return m;
  }();
  return built;
}

}  // namespace diminish::test
