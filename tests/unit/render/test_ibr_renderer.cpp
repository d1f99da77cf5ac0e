// The GPU image-based renderer through EGL against its CPU reference, and its parts that only a
// GPU run can show: read-back orientation, colour ratios, fallback targets, reduced and PBO
// read-back, the visibility test, the keyframe residency cache.
#include <gtest/gtest.h>

#include <GLES3/gl3.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <mutex>
#include <thread>

#include <opencv2/imgproc.hpp>

#include "algo/render/ibr_renderer.h"
#include "algo/render/keyframe_layer_cache.h"  // private to algo/render; its tests may look inside
#include "algo/render/synthetic_model.h"
#include "tests/unit/render/gpu_test_support.h"
#include "tests/unit/render/reference_renderer.h"

using namespace diminish;

namespace {

class IbrRendererTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const Result<void> current = test::gpuContext().makeCurrent();
    ASSERT_TRUE(current) << current.error();
  }
};

synthetic::HeightFieldOptions smallOptions() {
  synthetic::HeightFieldOptions o;
  o.grid = 8;
  o.cameras = 12;
  o.image_width = 160;
  o.image_height = 120;
  o.seed = 5;
  return o;
}

const synthetic::Scene& smallScene() {
  static const synthetic::Scene scene = synthetic::makeHeightField(smallOptions());
  return scene;
}

reference::Params referenceParams(const RenderSettings& s) {
  reference::Params p;
  p.k = s.k;
  p.alpha = s.weights.alpha, p.beta = s.weights.beta, p.gamma = s.weights.gamma, p.v_min = s.weights.v_min;
  p.relative_weights = s.weights.weighting == Weighting::Relative;
  p.visibility = s.visibility;
  p.visibility_tolerance = s.visibility_tolerance;
  p.visibility_downscale = s.visibility_downscale;
  return p;
}

struct Agreement {
  double psnr = 0;
  double coverage_mismatch = 0;  // pixels covered by one only, over pixels covered by either
  double depth_p99 = 0;          // 99th percentile of |relative depth error| where both have colour
  int covered = 0;
};

Agreement compare(const RenderedView& gpu, const reference::Image& ref) {
  Agreement a;
  cv::Mat both, either;
  cv::bitwise_and(gpu.coverage, ref.coverage, both);
  cv::bitwise_or(gpu.coverage, ref.coverage, either);
  a.covered = cv::countNonZero(both);
  a.coverage_mismatch = 1.0 - static_cast<double>(a.covered) / std::max(1, cv::countNonZero(either));
  a.psnr = reference::psnr(gpu.colour, ref.colour, both);
  std::vector<float> errors;
  for (int y = 0; y < both.rows; ++y)
    for (int x = 0; x < both.cols; ++x)
      if (both.at<uint8_t>(y, x)) {
        const float r = ref.depth.at<float>(y, x);
        errors.push_back(std::abs(gpu.depth.at<float>(y, x) - r) / r);
      }
  if (!errors.empty()) {
    std::sort(errors.begin(), errors.end());
    a.depth_p99 = errors[errors.size() * 99 / 100];
  }
  return a;
}

CameraIntrinsics smallView() { return synthetic::heightFieldIntrinsics(smallOptions()); }
WorldToCamera heldOutPose() { return synthetic::capPose(2.4, 12, 33); }

}  // namespace

TEST_F(IbrRendererTest, MatchesCpuReferenceForEveryKAndBlendMode) {
  const TexturedModel& model = smallScene().model;
  IbrRenderer renderer;
  renderer.setModel(model);
  for (Weighting weighting : {Weighting::Relative, Weighting::Paper}) {
    for (BlendMode mode : {BlendMode::Fans, BlendMode::SinglePass}) {
      for (int k = 1; k <= 3; ++k) {
        RenderSettings settings;
        settings.k = k;
        settings.blend = mode;
        settings.weights.weighting = weighting;
        const RenderedView gpu = renderModelAtPose(renderer, heldOutPose(), smallView(), settings);
        const reference::Image ref = reference::render(model, heldOutPose(), smallView(), referenceParams(settings));
        const Agreement a = compare(gpu, ref);
        const std::string name = weightingName(weighting) + " weights, " + blendModeName(mode) + " k=" + std::to_string(k);
        SCOPED_TRACE(name);
        std::printf("%s: PSNR %.1f dB over %d px, coverage mismatch %.4f, depth p99 %.2e\n", name.c_str(), a.psnr, a.covered,
                    a.coverage_mismatch, a.depth_p99);
        EXPECT_GT(a.covered, 8000);
        EXPECT_GE(a.psnr, 40.0);
        EXPECT_LT(a.coverage_mismatch, 0.02);
        EXPECT_LT(a.depth_p99, 1e-4);
      }
    }
  }
}

TEST_F(IbrRendererTest, BlendModesAgreeAndKChangesTheImage) {
  const TexturedModel& model = smallScene().model;
  IbrRenderer renderer;
  renderer.setModel(model);
  RenderSettings settings;
  settings.blend = BlendMode::Fans;
  const RenderedView fans = renderModelAtPose(renderer, heldOutPose(), smallView(), settings);
  settings.blend = BlendMode::SinglePass;
  const RenderedView single = renderModelAtPose(renderer, heldOutPose(), smallView(), settings);
  EXPECT_GE(reference::psnr(fans.colour, single.colour, single.coverage), 45.0);
  settings.k = 1;
  const RenderedView one = renderModelAtPose(renderer, heldOutPose(), smallView(), settings);
  // Per-camera tints make the choice of cameras visible: k = 1 is a different image.
  EXPECT_LT(reference::psnr(one.colour, single.colour, single.coverage), 40.0);
}

TEST_F(IbrRendererTest, DepthIsTheSurfaceCameraZ) {
  const synthetic::Scene& scene = smallScene();
  IbrRenderer renderer;
  renderer.setModel(scene.model);
  const RenderedView gpu = renderModelAtPose(renderer, heldOutPose(), smallView(), RenderSettings{});
  cv::Mat truth;
  synthetic::renderMesh(scene.model.vertices, scene.model.triangles, scene.colour, heldOutPose(), smallView(), {1, 1, 1}, &truth);
  int compared = 0, close = 0;
  for (int y = 0; y < truth.rows; ++y)
    for (int x = 0; x < truth.cols; ++x) {
      const float t = truth.at<float>(y, x), g = gpu.depth.at<float>(y, x);
      if (t <= 0 || g <= 0) continue;
      ++compared;
      close += std::abs(g - t) < 1e-4f * t;
    }
  EXPECT_GT(compared, 8000);
  EXPECT_GE(static_cast<double>(close) / compared, 0.99);
  EXPECT_EQ(gpu.depth.at<float>(0, 0), 0.0f);  // a corner the mesh does not reach
}

// A keyframe that sees a plane from the view's own pose, its image red at the top, blue at the
// bottom and green on the left: the read-back must come back the same way up and round.
TEST_F(IbrRendererTest, ReadBackRowsAreTopDownAndColumnsLeftToRight) {
  TexturedModel model;
  const CameraIntrinsics view = CameraIntrinsics::pinhole(80, 60, 60, 60, 39.5, 29.5);
  const WorldToCamera pose = synthetic::lookAt({0, 0, 2}, {0, 0, 0});
  // A plane filling the view's middle (its vertices must be inside the keyframe's image: a
  // camera gives no weight at a vertex it does not see).
  for (float y : {-0.9f, 0.9f})
    for (float x : {-1.2f, 1.2f}) model.vertices.emplace_back(x, y, 0.0f);
  model.triangles = {{0, 1, 3}, {0, 3, 2}};
  Keyframe kf;
  kf.intrinsics = view;
  kf.pose = pose;
  kf.image = cv::Mat(60, 80, CV_8UC3, cv::Scalar(0, 0, 200));                            // red
  kf.image.rowRange(30, 60).setTo(cv::Scalar(200, 0, 0));                                 // blue below
  kf.image(cv::Rect(0, 0, 20, 60)).setTo(cv::Scalar(0, 200, 0));                          // green left
  model.keyframes.push_back(kf);
  IbrRenderer renderer;
  renderer.setModel(model);
  RenderSettings settings;
  settings.k = 1;
  const RenderedView out = renderModelAtPose(renderer, pose, view, settings);
  // The plane spans pixels 4..75 across and 3..56 down.
  ASSERT_GT(cv::countNonZero(out.coverage), 70 * 50);
  EXPECT_EQ(out.colour.at<cv::Vec3b>(8, 60), cv::Vec3b(0, 0, 200));
  EXPECT_EQ(out.colour.at<cv::Vec3b>(51, 60), cv::Vec3b(200, 0, 0));
  EXPECT_EQ(out.colour.at<cv::Vec3b>(20, 10), cv::Vec3b(0, 200, 0));
  EXPECT_EQ(out.coverage.at<uint8_t>(1, 40), 0);
  EXPECT_NEAR(out.depth.at<float>(8, 60), 2.0f, 1e-4f);
}

TEST_F(IbrRendererTest, ColourRatiosMultiplyTheColour) {
  TexturedModel model = smallScene().model;
  IbrRenderer renderer;
  renderer.setModel(model);
  RenderSettings settings;
  const RenderedView plain = renderModelAtPose(renderer, heldOutPose(), smallView(), settings);
  // The same ratio everywhere: R kept, G halved, B quartered (ratios are R, G, B; images B, G, R).
  renderer.setColourRatios(std::vector<ColourRatio>(model.vertices.size(), ColourRatio(1.0f, 0.5f, 0.25f)));
  const RenderedView tinted = renderModelAtPose(renderer, heldOutPose(), smallView(), settings);
  double worst = 0;
  for (int y = 0; y < plain.colour.rows; ++y)
    for (int x = 0; x < plain.colour.cols; ++x) {
      if (!plain.coverage.at<uint8_t>(y, x)) continue;
      const cv::Vec3b a = plain.colour.at<cv::Vec3b>(y, x), b = tinted.colour.at<cv::Vec3b>(y, x);
      worst = std::max({worst, std::abs(b[2] - a[2] * 1.0), std::abs(b[1] - a[1] * 0.5), std::abs(b[0] - a[0] * 0.25)});
    }
  EXPECT_LE(worst, 1.5);
  // Ratios that vary per vertex are interpolated over the triangles (smooth shading), as the
  // reference does.
  model.colour_ratios.resize(model.vertices.size());
  for (size_t v = 0; v < model.vertices.size(); ++v) {
    const Eigen::Vector3f& p = model.vertices[v];
    model.colour_ratios[v] = ColourRatio(0.6f + 0.3f * p.x(), 1.0f, 0.8f - 0.2f * p.y());
  }
  renderer.setModel(model);
  const RenderedView shaded = renderModelAtPose(renderer, heldOutPose(), smallView(), settings);
  const reference::Image ref = reference::render(model, heldOutPose(), smallView(), referenceParams(settings));
  EXPECT_GE(compare(shaded, ref).psnr, 40.0);
}

TEST_F(IbrRendererTest, FallbackTargetsWithoutFloatBuffers) {
  const TexturedModel& model = smallScene().model;
  IbrRenderer renderer;
  renderer.setModel(model);
  RenderSettings settings;
  const RenderedView with_float = renderModelAtPose(renderer, heldOutPose(), smallView(), settings);
  ASSERT_TRUE(renderer.usesFloatTargets()) << "llvmpipe offers EXT_color_buffer_float; the fallback needs a baseline";
  settings.allow_float_targets = false;
  for (BlendMode mode : {BlendMode::Fans, BlendMode::SinglePass}) {
    settings.blend = mode;
    const RenderedView packed = renderModelAtPose(renderer, heldOutPose(), smallView(), settings);
    EXPECT_FALSE(renderer.usesFloatTargets());
    const reference::Image ref = reference::render(model, heldOutPose(), smallView(), referenceParams(settings));
    const Agreement a = compare(packed, ref);
    std::printf("RGBA8 targets, %s: PSNR %.1f dB\n", blendModeName(mode).c_str(), a.psnr);
    EXPECT_GE(a.psnr, mode == BlendMode::Fans ? 38.0 : 40.0);
    // Depth packed as the float's own bits comes back exactly.
    EXPECT_EQ(cv::norm(packed.depth, with_float.depth, cv::NORM_INF), 0.0);
  }
}

TEST_F(IbrRendererTest, ReducedReadBackAveragesBlocksAndKeepsNearestDepth) {
  const TexturedModel& model = smallScene().model;
  IbrRenderer renderer;
  renderer.setModel(model);
  RenderSettings settings;
  const RenderedView full = renderModelAtPose(renderer, heldOutPose(), smallView(), settings);
  for (int factor : {2, 4}) {
    settings.readback_downscale = factor;
    const RenderedView small = renderModelAtPose(renderer, heldOutPose(), smallView(), settings);
    ASSERT_EQ(small.colour.cols, 160 / factor);
    int checked = 0;
    for (int y = 0; y < small.colour.rows; ++y)
      for (int x = 0; x < small.colour.cols; ++x) {
        const cv::Rect block(x * factor, y * factor, factor, factor);
        if (cv::countNonZero(full.coverage(block)) != factor * factor) continue;  // whole blocks only
        const cv::Scalar mean = cv::mean(full.colour(block));
        const cv::Vec3b got = small.colour.at<cv::Vec3b>(y, x);
        for (int c = 0; c < 3; ++c) EXPECT_NEAR(got[c], mean[c], 1.5) << x << "," << y;
        double nearest;
        cv::minMaxLoc(full.depth(block), &nearest);
        EXPECT_FLOAT_EQ(small.depth.at<float>(y, x), static_cast<float>(nearest));
        ++checked;
      }
    EXPECT_GT(checked, 400);
  }
}

TEST_F(IbrRendererTest, PboReadBackLagsOneFrame) {
  const TexturedModel& model = smallScene().model;
  IbrRenderer renderer;
  renderer.setModel(model);
  RenderSettings settings;
  const WorldToCamera a = heldOutPose(), b = synthetic::capPose(2.3, 18, 80);
  const RenderedView direct_a = renderModelAtPose(renderer, a, smallView(), settings);
  const RenderedView direct_b = renderModelAtPose(renderer, b, smallView(), settings);
  settings.readback_pbo = true;
  renderer.setSettings(settings);
  renderer.prefetch(a, smallView());
  renderer.prefetch(b, smallView());
  IbrFrame frame;
  renderer.render(a, smallView(), frame);
  EXPECT_FALSE(frame.valid());
  renderer.render(b, smallView(), frame);
  ASSERT_TRUE(frame.valid());
  cv::Mat bgr;
  cv::cvtColor(frame.colour, bgr, cv::COLOR_BGRA2BGR);
  EXPECT_GE(reference::psnr(bgr, direct_a.colour, direct_a.coverage), 45.0);  // frame 1 returned frame 0 (pose a)
  EXPECT_TRUE(frame.pose.translation.isApprox(a.translation));
  const int64_t first = frame.frame;
  renderer.flush(frame);
  ASSERT_TRUE(frame.valid());
  EXPECT_EQ(frame.frame, first + 1);
  cv::cvtColor(frame.colour, bgr, cv::COLOR_BGRA2BGR);
  EXPECT_GE(reference::psnr(bgr, direct_b.colour, direct_b.coverage), 45.0);
  renderer.flush(frame);
  EXPECT_FALSE(frame.valid());
}

// Seen from the zenith, a band of background is hidden behind the red square in keyframe 0's
// view. Without the visibility test keyframe 0 paints the square's red onto it (ghosting); with
// it, keyframe 0 is dropped there and the band shows the background.
TEST_F(IbrRendererTest, VisibilityTestRemovesACameraOccludedByAForegroundPlane) {
  const synthetic::Scene scene = synthetic::makeOccluderScene();
  const CameraIntrinsics view = scene.model.keyframes[0].intrinsics;
  const WorldToCamera pose = synthetic::lookAt({0, 0, 2.6}, {0, 0, 0});
  const cv::Mat truth = synthetic::renderMesh(scene.model.vertices, scene.model.triangles, scene.colour, pose, view);
  // The band: background points with x in [0.5, 0.85], |y| < 0.3, found through the true depth.
  cv::Mat band(view.height, view.width, CV_8U, cv::Scalar(0));
  const CameraToWorld to_world = pose.inverse();
  for (int y = 0; y < view.height; ++y)
    for (int x = 0; x < view.width; ++x) {
      const Eigen::Vector3d ray = view.unproject({double(x), double(y)});
      const Eigen::Vector3d p = to_world.apply(ray * (2.6 / ray.z()));  // the z = 0 plane at depth 2.6
      if (p.x() > 0.5 && p.x() < 0.85 && std::abs(p.y()) < 0.3) band.at<uint8_t>(y, x) = 255;
    }
  ASSERT_GT(cv::countNonZero(band), 300);
  IbrRenderer renderer;
  renderer.setModel(scene.model);
  RenderSettings settings;
  settings.k = 3;
  const auto band_error = [&](const RenderedView& r) {
    cv::Mat diff;
    cv::absdiff(r.colour, truth, diff);
    return cv::mean(diff, band);
  };
  settings.visibility = false;
  const RenderedView ghosted = renderModelAtPose(renderer, pose, view, settings);
  settings.visibility = true;
  const RenderedView clean = renderModelAtPose(renderer, pose, view, settings);
  const cv::Scalar before = band_error(ghosted), after = band_error(clean);
  std::printf("band error (B, G, R): without visibility %.1f %.1f %.1f, with %.1f %.1f %.1f\n", before[0], before[1], before[2],
              after[0], after[1], after[2]);
  EXPECT_GT(before[2], 25.0);  // red bled into the band
  EXPECT_LT(after[2], 4.0);
  EXPECT_LT(after[0], 4.0);
  // And the GPU's visibility test agrees with the reference's.
  const reference::Image ref = reference::render(scene.model, pose, view, referenceParams(settings));
  EXPECT_GE(compare(clean, ref).psnr, 35.0);
}

TEST_F(IbrRendererTest, ResidencyCacheHonoursItsBudgetAsTheViewMoves) {
  synthetic::HeightFieldOptions options = smallOptions();
  options.cameras = 40;
  options.seed = 11;
  const synthetic::Scene scene = synthetic::makeHeightField(options);
  const size_t layer_bytes = size_t{4} * 160 * 120;
  IbrRenderer renderer;
  renderer.setModel(scene.model);
  RenderSettings settings;
  settings.texture_budget_bytes = 10 * layer_bytes + layer_bytes / 2;
  renderer.setSettings(settings);
  const KeyframeLayerCache* cache = renderer.cache();
  ASSERT_EQ(cache->capacity(), 10);
  EXPECT_LE(cache->bytesAllocated(), settings.texture_budget_bytes);
  IbrFrame frame;
  for (int i = 0; i < 60; ++i) {
    renderer.render(synthetic::capPose(2.3, 25, i * 6.0), smallView(), frame);
    int resident = 0;
    for (uint8_t r : cache->residentMask()) resident += r;
    ASSERT_LE(resident, 10);
    EXPECT_LE(renderer.stats().uploads, settings.max_uploads_per_frame);
    std::this_thread::sleep_for(std::chrono::milliseconds(2));  // let the loader work
  }
  EXPECT_GT(cache->stats().evictions, 0);
  // It still draws: later frames have colour on most of the mesh.
  std::vector<cv::Mat> channels;
  cv::split(frame.colour, channels);
  EXPECT_GT(cv::countNonZero(channels[3]), 6000);
  // A budget below one layer is refused with a message that says so.
  settings.texture_budget_bytes = layer_bytes / 2;
  try {
    renderer.setSettings(settings);
    FAIL() << "a budget below one layer was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("cannot hold one"), std::string::npos) << e.what();
  }
}

namespace {
// Keyframe images whose loads block until open() (a disk that does not answer). Checked by
// structure, not by the clock: render() returns while every load is still blocked.
class BlockedImages : public KeyframeImageSource {
 public:
  explicit BlockedImages(const TexturedModel& model) : model_(model) {}
  bool load(size_t index, cv::Mat& image, std::string& why) override {
    ++started;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      opened_.wait(lock, [this] { return open_; });
    }
    ++loads;
    return model_.load(index, image, why);
  }
  void open() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      open_ = true;
    }
    opened_.notify_all();
  }
  std::atomic<int> started{0}, loads{0};

 private:
  ModelKeyframeImages model_;
  std::mutex mutex_;
  std::condition_variable opened_;
  bool open_ = false;
};
}  // namespace

TEST_F(IbrRendererTest, RenderNeverWaitsForAKeyframeImage) {
  const TexturedModel& model = smallScene().model;
  auto blocked = std::make_shared<BlockedImages>(model);
  // Should render() wait for a load, the loads would never end: a watchdog opens them after a
  // minute so that the test fails instead of hanging.
  std::atomic<bool> rendered{false}, watchdog_opened{false};
  std::thread watchdog([&] {
    for (int i = 0; i < 600 && !rendered; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(100));
    if (!rendered) {
      watchdog_opened = true;
      blocked->open();
    }
  });
  IbrRenderer renderer;
  renderer.setModel(model, blocked);
  IbrFrame frame;
  std::vector<cv::Mat> channels;
  int covered_while_blocked = 0;
  for (int i = 0; i < 6; ++i) {
    renderer.render(heldOutPose(), smallView(), frame);
    cv::split(frame.colour, channels);
    covered_while_blocked += cv::countNonZero(channels[3]);
  }
  rendered = true;
  const int loaded_while_rendering = blocked->loads.load();
  EXPECT_FALSE(watchdog_opened) << "render() waited for a keyframe image";
  EXPECT_EQ(loaded_while_rendering, 0);
  EXPECT_EQ(covered_while_blocked, 0) << "drew with keyframes that were never loaded";
  // The loads were asked for in the background and were under way.
  for (int i = 0; i < 200 && blocked->started.load() == 0; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  EXPECT_GT(blocked->started.load(), 0);
  // Once the images arrive, later frames use them.
  blocked->open();
  int late = 0;
  for (int i = 0; i < 500 && late < 8000; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    renderer.render(heldOutPose(), smallView(), frame);
    cv::split(frame.colour, channels);
    late = cv::countNonZero(channels[3]);
  }
  EXPECT_GE(late, 8000);
  EXPECT_GT(blocked->loads.load(), 0);
  watchdog.join();
}

TEST_F(IbrRendererTest, DownscaledTexturesUseAQuarterOfTheMemory) {
  const TexturedModel& model = smallScene().model;
  IbrRenderer renderer;
  renderer.setModel(model);
  RenderSettings settings;
  const RenderedView full = renderModelAtPose(renderer, heldOutPose(), smallView(), settings);
  const size_t full_bytes = renderer.cache()->bytesPerLayer();
  settings.texture_downscale = 2;
  const RenderedView half = renderModelAtPose(renderer, heldOutPose(), smallView(), settings);
  EXPECT_EQ(renderer.cache()->bytesPerLayer() * 4, full_bytes);
  const double quality = reference::psnr(half.colour, full.colour, full.coverage);
  std::printf("textures at half size: PSNR %.1f dB against full-size textures\n", quality);
  EXPECT_GT(quality, 25.0);
  EXPECT_LT(quality, 60.0);  // it did change the image
}

TEST_F(IbrRendererTest, RejectsBadModelsViewsAndSettings) {
  IbrRenderer renderer;
  TexturedModel empty;
  EXPECT_THROW(renderer.setModel(empty), std::invalid_argument);
  TexturedModel no_keyframes = smallScene().model;
  no_keyframes.keyframes.clear();
  EXPECT_THROW(renderer.setModel(no_keyframes), std::invalid_argument);
  TexturedModel bad_index = smallScene().model;
  bad_index.triangles.push_back({0, 1, 100000});
  EXPECT_THROW(renderer.setModel(bad_index), std::invalid_argument);
  IbrFrame frame;
  EXPECT_THROW(renderer.render(heldOutPose(), smallView(), frame), std::logic_error);  // no model yet
  renderer.setModel(smallScene().model);
  CameraIntrinsics distorted = smallView();
  distorted.distortion[0] = 0.1;
  EXPECT_THROW(renderer.render(heldOutPose(), distorted, frame), std::invalid_argument);
  RenderSettings settings;
  settings.k = 0;
  EXPECT_THROW(renderer.setSettings(settings), std::invalid_argument);
  settings = {};
  settings.readback_downscale = 3;
  EXPECT_THROW(renderer.setSettings(settings), std::invalid_argument);
  settings = {};
  settings.readback_downscale = 4;
  renderer.setSettings(settings);
  CameraIntrinsics odd = smallView();
  odd.width = 162;
  EXPECT_THROW(renderer.render(heldOutPose(), odd, frame), std::invalid_argument);
}
