// The still-camera capture (issue 20, algo/capture/still_camera.h): the per-pixel median, the
// monitor that says whether the camera moved (on the real ViSP cube video, still until frame 17),
// and the model it makes.
#include <random>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "algo/capture/capture_session.h"
#include "algo/capture/still_camera.h"
#include "tests/unit/capture/capture_test_data.h"

using namespace diminish;
using namespace diminish::test;

namespace {

cv::Mat noise(int rows, int cols, int type, uint32_t seed) {
  cv::Mat m(rows, cols, type);
  cv::RNG rng(seed);
  rng.fill(m, cv::RNG::UNIFORM, 0, 256);
  return m;
}

struct MonitorRun {
  explicit MonitorRun(const CaptureOptions& options) : monitor(options), options(options) {}
  void feed(const cv::Mat& grey) {
    current = 1 - current;
    pyramids[current].build(grey, options);
    monitor.feed(grey, grey, pyramids[current], first ? LkPyramid{} : pyramids[1 - current], 0);
    first = false;
  }
  StillCameraMonitor monitor;
  CaptureOptions options;
  LkPyramid pyramids[2];
  int current = 0;
  bool first = true;
};

}  // namespace

TEST(StillCamera, PerPixelMedianDropsWhatPassesThrough) {
  for (const int type : {CV_8UC1, CV_8UC3}) {
    const cv::Mat background = noise(48, 64, type, 7);
    std::vector<cv::Mat> frames;
    for (int i = 0; i < 9; ++i) {
      cv::Mat f = background.clone();
      // Something crosses the view: each place is covered in fewer than half of the frames.
      if (i % 2 == 0) cv::rectangle(f, cv::Rect(4 * i, 10, 12, 12), cv::Scalar::all(255), cv::FILLED);
      frames.push_back(f);
    }
    const cv::Mat median = perPixelMedian(frames);
    ASSERT_EQ(median.type(), type);
    EXPECT_EQ(cv::norm(median, background, cv::NORM_INF), 0.0);
  }
  // Sensor noise: the median of noisy copies is nearer the scene than any one copy.
  const cv::Mat scene(40, 40, CV_8UC1, cv::Scalar(128));
  std::vector<cv::Mat> noisy;
  for (int i = 0; i < 15; ++i) {
    cv::Mat n(scene.size(), CV_16SC1), f;
    cv::randn(n, 0, 6);
    scene.convertTo(f, CV_16SC1);
    f += n;
    f.convertTo(f, CV_8UC1);
    noisy.push_back(f);
  }
  EXPECT_LT(cv::norm(perPixelMedian(noisy), scene, cv::NORM_L2), 0.5 * cv::norm(noisy[0], scene, cv::NORM_L2));
  EXPECT_THROW(perPixelMedian({}), std::invalid_argument);
  EXPECT_THROW(perPixelMedian({scene, cv::Mat(10, 10, CV_8UC1)}), std::invalid_argument);
}

TEST(StillCamera, TheModelIsOneKeyframeOnAPlaneThatOverhangsTheImage) {
  const CameraIntrinsics k = CameraIntrinsics::pinhole(320, 240, 300, 300, 160, 120);
  const std::vector<cv::Mat> frames(3, noise(240, 320, CV_8UC3, 3));
  const TexturedModel m = buildStillModel(frames, k, 42);
  EXPECT_EQ(m.metadata.camera_motion, "still");
  ASSERT_EQ(m.keyframes.size(), 1u);
  EXPECT_EQ(m.keyframes[0].timestamp_ns, 42);
  EXPECT_EQ((m.keyframes[0].pose.rotation - Eigen::Matrix3d::Identity()).norm(), 0.0);
  EXPECT_EQ(m.keyframes[0].pose.translation.norm(), 0.0);
  ASSERT_TRUE(m.scene_up);
  EXPECT_EQ(*m.scene_up, Eigen::Vector3d(0, -1, 0));
  double min_u = 1e9, max_u = -1e9, min_v = 1e9, max_v = -1e9;
  for (const Eigen::Vector3f& v : m.vertices) {
    EXPECT_EQ(v.z(), 1.0f);
    const Eigen::Vector2d p = k.project(v.cast<double>());
    min_u = std::min(min_u, p.x()), max_u = std::max(max_u, p.x());
    min_v = std::min(min_v, p.y()), max_v = std::max(max_v, p.y());
  }
  // A knock of a few pixels still finds the plane under every border pixel.
  EXPECT_LT(min_u, -20);
  EXPECT_GT(max_u, 320 + 20);
  EXPECT_LT(min_v, -20);
  EXPECT_GT(max_v, 240 + 20);
  // Counter-clockwise as displayed (negative signed area with y down), like the capture's mesh.
  for (const Triangle& t : m.triangles) {
    const Eigen::Vector2d a = k.project(m.vertices[t[0]].cast<double>()), b = k.project(m.vertices[t[1]].cast<double>()),
                          c = k.project(m.vertices[t[2]].cast<double>());
    EXPECT_LT((b - a).x() * (c - a).y() - (b - a).y() * (c - a).x(), 0);
  }
  EXPECT_EQ(m.fans.size(), m.vertices.size());
  EXPECT_EQ(m.colour_ratios.size(), m.vertices.size());
}

TEST(StillCamera, TheMonitorSeesTheCubeCameraStillUntilItMovesAndAKnockEndsTheRun) {
  const Sequence seq = vispCubeMoving();
  if (seq.images.size() < 80) GTEST_SKIP() << "visp-cube-moving not in the shared data";
  std::vector<cv::Mat> grey;
  for (int i = 0; i < 40; ++i) grey.push_back(cv::imread(seq.images[size_t(i)].string(), cv::IMREAD_GRAYSCALE));
  CaptureOptions options;
  {
    MonitorRun still(options);
    for (int i = 0; i < 12; ++i) still.feed(grey[size_t(i)]);
    EXPECT_TRUE(still.monitor.isStill());
    EXPECT_EQ(still.monitor.runFrames(), 12);
    EXPECT_EQ(still.monitor.framesBeforeRun(), 0);
    EXPECT_EQ(still.monitor.keptFrames().size(), 12u);
    EXPECT_GT(still.monitor.unmovedFraction(), 0.9);
    EXPECT_EQ(still.monitor.notStillReason(), "");
    // A knock: the same view, 3 pixels across. The run ends there and starts again.
    cv::Mat knocked;
    cv::warpAffine(grey[11], knocked, cv::Matx23d(1, 0, 3, 0, 1, 2), grey[11].size(), cv::INTER_LINEAR, cv::BORDER_REPLICATE);
    still.feed(knocked);
    EXPECT_EQ(still.monitor.runFrames(), 1);
    EXPECT_FALSE(still.monitor.isStill());
    EXPECT_NE(still.monitor.notStillReason().find("the camera moved"), std::string::npos) << still.monitor.notStillReason();
  }
  {
    // Frames 17-39: the camera moves; no run there grows to a still camera.
    MonitorRun moving(options);
    int longest = 0;
    for (int i = 17; i < 40; ++i) {
      moving.feed(grey[size_t(i)]);
      longest = std::max(longest, moving.monitor.runFrames());
    }
    EXPECT_LT(longest, options.min_still_frames);
    EXPECT_FALSE(moving.monitor.isStill());
  }
  {
    // A long still run keeps at most max_still_frames_kept frames, spread over the run.
    CaptureOptions few = options;
    few.max_still_frames_kept = 5;
    MonitorRun still(few);
    for (int i = 0; i < 17; ++i) still.feed(grey[size_t(i)]);
    EXPECT_EQ(still.monitor.runFrames(), 17);
    EXPECT_LE(still.monitor.keptFrames().size(), 5u);
    EXPECT_GE(still.monitor.keptFrames().size(), 3u);
  }
}

TEST(StillCamera, ACaptureSessionOfTheStillPartMakesAStillModel) {
  const Sequence seq = vispCubeMoving();
  if (seq.images.size() < 80) GTEST_SKIP() << "visp-cube-moving not in the shared data";
  CaptureSession session(seq.intrinsics, CaptureOptions{});
  const LiveRun run = runLive(session, seq, 12, false);
  EXPECT_EQ(run.progress.front().camera_motion, "moving");  // one frame proves nothing yet
  EXPECT_EQ(run.progress.back().camera_motion, "still");
  EXPECT_EQ(run.progress.back().still_frames, 12);
  EXPECT_NE(run.progress.back().message.find("still camera"), std::string::npos) << run.progress.back().message;
  ASSERT_EQ(session.noModelReason(), "");
  const CaptureSummary summary = session.finish();
  EXPECT_EQ(summary.keyframes, 1u);
  EXPECT_EQ(session.model().metadata.camera_motion, "still");
  EXPECT_EQ(session.model().keyframes[0].timestamp_ns, 11 * 33'333'333);  // the run's last frame

  // The whole moving sequence bootstraps as before: parallax wins over the still start.
  CaptureSession moving(seq.intrinsics, CaptureOptions{});
  const LiveRun all = runLive(moving, seq, 40);
  EXPECT_EQ(all.progress.back().camera_motion, "parallax");
  EXPECT_EQ(moving.model().metadata.camera_motion, "parallax");
  EXPECT_GT(moving.model().keyframes.size(), 1u);

  // Too short to be still, too little motion to bootstrap: no model, and why.
  CaptureSession short_one(seq.intrinsics, CaptureOptions{});
  runLive(short_one, seq, 5, false);
  EXPECT_NE(short_one.noModelReason().find("still for 5 frames (a still camera needs 10)"), std::string::npos)
      << short_one.noModelReason();
  EXPECT_THROW(short_one.finish(), std::logic_error);
}
