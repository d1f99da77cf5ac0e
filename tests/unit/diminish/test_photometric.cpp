// Section 5 on the CPU: per-vertex colour ratios measured around the ROI (eq. 5) and carried into
// it (eq. 6), with an IBR stand-in that applies the ratios the way the GPU renderer does (per
// vertex, interpolated over the triangles), and the per-frame cost of the ROI steps.
#include <chrono>
#include <cmath>
#include <cstdio>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "algo/diminish/compositor.h"
#include "algo/diminish/photometric_registration.h"
#include "algo/diminish/roi.h"
#include "algo/render/synthetic_model.h"

using namespace diminish;

namespace {

// A flat grid (z = 0) of n x n vertices over [-extent, extent]^2, triangles as the synthetic models.
struct PlaneGrid {
  TexturedModel model;
  int n = 0;
  float extent = 1;
};

PlaneGrid planeGrid(int n, float extent = 1) {
  PlaneGrid grid;
  grid.n = n;
  grid.extent = extent;
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i)
      grid.model.vertices.emplace_back(-extent + 2 * extent * i / (n - 1), -extent + 2 * extent * j / (n - 1), 0.0f);
  for (int j = 0; j + 1 < n; ++j)
    for (int i = 0; i + 1 < n; ++i) {
      const uint32_t a = j * n + i, b = a + 1, c = a + n, d = c + 1;
      grid.model.triangles.push_back({a, b, d});
      grid.model.triangles.push_back({a, d, c});
    }
  grid.model.fans = buildTriangleFans(grid.model.triangles, grid.model.vertices.size());
  return grid;
}

// B, G, R in [0.3, 0.7], so that gains up to 1.4 do not saturate.
cv::Vec3f surfaceColour(const Eigen::Vector3f& p) {
  return {0.5f + 0.2f * std::sin(5.0f * p.x() + 2.0f * std::sin(3.0f * p.y())),
          0.5f + 0.2f * std::sin(4.0f * p.y() + 1.3f) * std::cos(2.0f * p.x()), 0.5f + 0.2f * std::cos(3.0f * (p.x() + p.y()))};
}

// The ratio at a point of the grid: the vertices' ratios interpolated over the triangle (abd or adc).
ColourRatio ratioAt(const PlaneGrid& grid, const std::vector<ColourRatio>& ratios, const Eigen::Vector3f& p) {
  const float step = 2 * grid.extent / (grid.n - 1);
  const float gx = (p.x() + grid.extent) / step, gy = (p.y() + grid.extent) / step;
  const int i = std::clamp(int(std::floor(gx)), 0, grid.n - 2), j = std::clamp(int(std::floor(gy)), 0, grid.n - 2);
  const float s = gx - i, t = gy - j;
  const uint32_t a = j * grid.n + i, b = a + 1, c = a + grid.n, d = c + 1;
  if (s >= t) return (1 - s) * ratios[a] + (s - t) * ratios[b] + t * ratios[d];
  return (1 - t) * ratios[a] + s * ratios[d] + (t - s) * ratios[c];
}

struct Ibr {
  cv::Mat bgra, depth;
};

// What the renderer draws with `ratios` applied (ratios R, G, B; images B, G, R).
Ibr renderIbr(const PlaneGrid& grid, const std::vector<ColourRatio>& ratios, const WorldToCamera& pose, const CameraIntrinsics& view) {
  Ibr ibr;
  const cv::Mat bgr = synthetic::renderMesh(
      grid.model.vertices, grid.model.triangles,
      [&](const Eigen::Vector3f& p) {
        const cv::Vec3f c = surfaceColour(p);
        const ColourRatio r = ratioAt(grid, ratios, p);
        return cv::Vec3f(c[0] * r[2], c[1] * r[1], c[2] * r[0]);
      },
      pose, view, {1, 1, 1}, &ibr.depth);
  cv::cvtColor(bgr, ibr.bgra, cv::COLOR_BGR2BGRA);
  cv::Mat coverage = ibr.depth > 0;
  cv::insertChannel(coverage, ibr.bgra, 3);
  return ibr;
}

// live = IBR(ones) x gain, the gain (R, G, B) a function of the pixel.
template <typename Gain>
cv::Mat liveFrom(const Ibr& plain, Gain gain) {
  cv::Mat live(plain.bgra.size(), CV_8UC3);
  for (int y = 0; y < live.rows; ++y)
    for (int x = 0; x < live.cols; ++x) {
      const cv::Vec4b p = plain.bgra.at<cv::Vec4b>(y, x);
      const Eigen::Vector3f g = gain(x, y);
      live.at<cv::Vec3b>(y, x) = cv::Vec3b(cv::saturate_cast<uint8_t>(p[0] * g[2]), cv::saturate_cast<uint8_t>(p[1] * g[1]),
                                           cv::saturate_cast<uint8_t>(p[2] * g[0]));
    }
  return live;
}

CameraIntrinsics vgaView() { return CameraIntrinsics::pinhole(640, 480, 550, 550, 319.5, 239.5); }
WorldToCamera gridPose() { return synthetic::capPose(2.4, 20, 30); }

Roi objectOnTheGrid() {
  Roi roi;
  roi.base_centre = {0.1, -0.1, 0};
  roi.radius = 0.25;
  roi.height = 0.3;
  return roi;
}

Eigen::Vector2d projected(const Eigen::Vector3f& v, const WorldToCamera& pose, const CameraIntrinsics& view) {
  return view.project(pose.apply(v.cast<double>()));
}

}  // namespace

TEST(PhotometricRegistration, UniformGainConvergesAndFillsTheRoi) {
  const PlaneGrid grid = planeGrid(30);
  const CameraIntrinsics view = vgaView();
  const WorldToCamera pose = gridPose();
  const ColourRatio gain(0.7f, 0.9f, 1.2f);
  cv::Mat roi_mask;
  ASSERT_TRUE(rasterizeRoi(objectOnTheGrid(), pose, view, roi_mask));
  const std::vector<ColourRatio> ones(grid.model.vertices.size(), ColourRatio::Ones());
  cv::Mat live = liveFrom(renderIbr(grid, ones, pose, view), [&](int, int) { return gain; });
  // The object to diminish, in the live frame only: bright and saturated, it would pull any ratio measured on it.
  live.setTo(cv::Scalar(30, 220, 250), roi_mask);

  PhotometricRegistration registration;
  registration.setModel(grid.model);
  std::vector<size_t> in_roi;
  for (size_t v = 0; v < grid.model.vertices.size(); ++v) {
    const Eigen::Vector2d px = projected(grid.model.vertices[v], pose, view);
    if (px.x() >= 0 && px.y() >= 0 && px.x() < 639.5 && px.y() < 479.5 && roi_mask.at<uint8_t>(int(std::lround(px.y())), int(std::lround(px.x()))))
      in_roi.push_back(v);
  }
  ASSERT_GE(in_roi.size(), 8u);
  double measured_error = 0, roi_error = 0;
  for (int frame = 1; frame <= 20; ++frame) {
    const Ibr ibr = renderIbr(grid, registration.ratios(), pose, view);
    registration.update(live, ibr.bgra, ibr.depth, roi_mask, pose, view);
    measured_error = roi_error = 0;
    for (size_t v = 0; v < grid.model.vertices.size(); ++v)
      if (registration.measuredChannels()[v] == 7)
        measured_error = std::max(measured_error, double((registration.ratios()[v] - gain).cwiseAbs().maxCoeff()));
    for (size_t v : in_roi) {
      EXPECT_EQ(registration.measuredChannels()[v], 0) << "vertex " << v << " inside the ROI was measured";
      roi_error = std::max(roi_error, double((registration.ratios()[v] - gain).cwiseAbs().maxCoeff()));
    }
    if (frame % 4 == 0 || frame <= 3)
      std::printf("frame %2d: %zu measured, %zu propagated; worst measured |ratio - gain| %.4f, worst in the ROI (%zu) %.4f\n", frame,
                  registration.stats().measured, registration.stats().propagated, measured_error, in_roi.size(), roi_error);
    if (frame == 6) {
      EXPECT_LT(measured_error, 0.03) << "measured vertices converge within a few frames";
    }
  }
  EXPECT_GT(registration.stats().measured, 300u);
  EXPECT_EQ(registration.stats().measured + registration.stats().propagated, grid.model.vertices.size());
  EXPECT_LT(measured_error, 0.01);
  EXPECT_LT(roi_error, 0.02);
  // reset() goes back to the start.
  registration.reset();
  for (const ColourRatio& r : registration.ratios()) ASSERT_EQ(r, ColourRatio::Ones());
}

TEST(PhotometricRegistration, RatiosFollowAGainRampAcrossTheImage) {
  const PlaneGrid grid = planeGrid(30);
  const CameraIntrinsics view = vgaView();
  const WorldToCamera pose = gridPose();
  // Left dark, right bright, and a different slope per channel.
  auto gain = [](double x) {
    const float u = float(x / 639.0);
    return ColourRatio(0.6f + 0.8f * u, 1.0f, 1.3f - 0.5f * u);
  };
  const std::vector<ColourRatio> ones(grid.model.vertices.size(), ColourRatio::Ones());
  const cv::Mat live = liveFrom(renderIbr(grid, ones, pose, view), [&](int x, int) { return gain(x); });
  PhotometricRegistration registration;
  registration.setModel(grid.model);
  for (int frame = 0; frame < 20; ++frame) {
    const Ibr ibr = renderIbr(grid, registration.ratios(), pose, view);
    registration.update(live, ibr.bgra, ibr.depth, cv::Mat(), pose, view);
  }
  double worst = 0, lowest_red = 10, highest_red = 0;
  size_t checked = 0;
  for (size_t v = 0; v < grid.model.vertices.size(); ++v) {
    if (registration.measuredChannels()[v] != 7) continue;
    const ColourRatio expected = gain(projected(grid.model.vertices[v], pose, view).x());
    worst = std::max(worst, double((registration.ratios()[v] - expected).cwiseAbs().maxCoeff()));
    lowest_red = std::min(lowest_red, double(registration.ratios()[v][0]));
    highest_red = std::max(highest_red, double(registration.ratios()[v][0]));
    ++checked;
  }
  std::printf("ramp: %zu vertices measured, worst |ratio - gain at the vertex| %.4f, red ratio from %.3f to %.3f\n", checked, worst,
              lowest_red, highest_red);
  EXPECT_GT(checked, 300u);
  EXPECT_LT(worst, 0.03);
  EXPECT_GT(highest_red - lowest_red, 0.5);
}

TEST(PhotometricRegistration, PatchesTouchingTheRoiAreNotMeasured) {
  const PlaneGrid grid = planeGrid(30);
  const CameraIntrinsics view = vgaView();
  const WorldToCamera pose = gridPose();
  const std::vector<ColourRatio> ones(grid.model.vertices.size(), ColourRatio::Ones());
  const Ibr ibr = renderIbr(grid, ones, pose, view);
  const cv::Mat live = liveFrom(ibr, [](int, int) { return ColourRatio(0.8f, 0.8f, 0.8f); });
  PhotometricRegistration registration;
  registration.setModel(grid.model);
  registration.update(live, ibr.bgra, ibr.depth, cv::Mat(), pose, view);
  // A vertex near the centre, not near a rounding boundary.
  size_t chosen = SIZE_MAX;
  cv::Point at;
  for (size_t v = 0; v < grid.model.vertices.size() && chosen == SIZE_MAX; ++v) {
    const Eigen::Vector2d px = projected(grid.model.vertices[v], pose, view);
    const double fx = px.x() - std::floor(px.x()), fy = px.y() - std::floor(px.y());
    if (registration.measuredChannels()[v] == 7 && std::abs(px.x() - 320) < 80 && std::abs(px.y() - 240) < 80 &&
        std::abs(fx - 0.5) > 0.1 && std::abs(fy - 0.5) > 0.1) {
      chosen = v;
      at = cv::Point(int(std::lround(px.x())), int(std::lround(px.y())));
    }
  }
  ASSERT_NE(chosen, SIZE_MAX);
  const int half = registration.options().patch / 2;
  for (const auto& [offset, measured] : std::vector<std::pair<cv::Point, bool>>{
           {{half, 0}, false}, {{-half, half}, false}, {{0, -half}, false}, {{half + 1, 0}, true}, {{0, -half - 1}, true}}) {
    cv::Mat roi = cv::Mat::zeros(480, 640, CV_8U);
    roi.at<uint8_t>(at + offset) = 1;  // any non-zero value is inside
    registration.update(live, ibr.bgra, ibr.depth, roi, pose, view);
    EXPECT_EQ(registration.measuredChannels()[chosen], measured ? 7 : 0) << "ROI pixel at offset " << offset;
  }
}

TEST(PhotometricRegistration, OnlyVisibleCoveredBrightEnoughPatchesAreMeasured) {
  const PlaneGrid grid = planeGrid(30);
  const CameraIntrinsics view = vgaView();
  const WorldToCamera pose = gridPose();
  const std::vector<ColourRatio> ones(grid.model.vertices.size(), ColourRatio::Ones());
  Ibr ibr = renderIbr(grid, ones, pose, view);
  // Blue too dark to measure anywhere (IBR patch mean below min_patch_mean = 8).
  std::vector<cv::Mat> channels;
  cv::split(ibr.bgra, channels);
  channels[0].setTo(5, channels[3]);
  cv::merge(channels, ibr.bgra);
  const cv::Mat live = liveFrom(ibr, [](int, int) { return ColourRatio(0.7f, 1.1f, 1.3f); });
  PhotometricRegistration registration;
  registration.setModel(grid.model);
  registration.update(live, ibr.bgra, ibr.depth, cv::Mat(), pose, view);
  size_t red_green = 0;
  for (size_t v = 0; v < grid.model.vertices.size(); ++v) {
    EXPECT_EQ(registration.measuredChannels()[v] & 4, 0) << "blue measured at vertex " << v;
    if (registration.measuredChannels()[v] == 3) ++red_green;
    // Blue is carried from neighbours that never measured it: it stays 1.
    EXPECT_FLOAT_EQ(registration.ratios()[v][2], 1.0f);
  }
  EXPECT_GT(red_green, 300u);
  EXPECT_EQ(registration.stats().measured, 0u);

  // Occluded (the IBR surface is nearer than the vertex) or not covered: not measured.
  size_t chosen = SIZE_MAX;
  for (size_t v = 0; v < grid.model.vertices.size() && chosen == SIZE_MAX; ++v)
    if (registration.measuredChannels()[v] == 3) chosen = v;
  const Eigen::Vector2d px = projected(grid.model.vertices[chosen], pose, view);
  const cv::Point at(int(std::lround(px.x())), int(std::lround(px.y())));
  Ibr occluded = ibr;
  occluded.depth = ibr.depth.clone();
  occluded.depth.at<float>(at) *= 0.9f;
  registration.update(live, occluded.bgra, occluded.depth, cv::Mat(), pose, view);
  EXPECT_EQ(registration.measuredChannels()[chosen], 0);
  Ibr uncovered = ibr;
  uncovered.bgra = ibr.bgra.clone();
  uncovered.bgra.at<cv::Vec4b>(at + cv::Point(7, 7))[3] = 0;
  registration.update(live, uncovered.bgra, ibr.depth, cv::Mat(), pose, view);
  EXPECT_EQ(registration.measuredChannels()[chosen], 0);
  registration.update(live, ibr.bgra, ibr.depth, cv::Mat(), pose, view);
  EXPECT_EQ(registration.measuredChannels()[chosen], 3);
}

TEST(PhotometricRegistration, RatiosAreClamped) {
  const PlaneGrid grid = planeGrid(12);
  const CameraIntrinsics view = vgaView();
  const WorldToCamera pose = gridPose();
  Ibr ibr = renderIbr(grid, std::vector<ColourRatio>(grid.model.vertices.size(), ColourRatio::Ones()), pose, view);
  ibr.bgra.setTo(cv::Scalar(20, 20, 20, 255), ibr.depth > 0);
  cv::Mat live(480, 640, CV_8UC3, cv::Scalar(250, 250, 2));
  PhotometricOptions options;
  options.smoothing = 1;
  PhotometricRegistration registration(options);
  registration.setModel(grid.model);
  registration.update(live, ibr.bgra, ibr.depth, cv::Mat(), pose, view);
  size_t measured = 0;
  for (size_t v = 0; v < grid.model.vertices.size(); ++v)
    if (registration.measuredChannels()[v] == 7) {
      ++measured;
      EXPECT_FLOAT_EQ(registration.ratios()[v][0], 0.25f);  // red 2 / 20, clamped up
      EXPECT_FLOAT_EQ(registration.ratios()[v][2], 4.0f);   // blue 250 / 20, clamped down
    }
  EXPECT_GT(measured, 20u);
}

// Eq. 6 on a hand-made fan: vertex 0 at the origin, neighbours at distances 1, 1, 2, 2, nothing
// in view; one sweep runs in vertex order (nothing is measured), in place.
TEST(PhotometricRegistration, Eq6IsTheInverseDistanceWeightedMeanOfTheFanNeighbours) {
  TexturedModel model;
  model.vertices = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {-2, 0, 0}, {0, -2, 0}};
  model.triangles = {{0, 1, 2}, {0, 2, 3}, {0, 3, 4}, {0, 4, 1}};
  model.fans = buildTriangleFans(model.triangles, model.vertices.size());
  model.colour_ratios = {{1, 1, 1}, {0.5f, 1, 1}, {1, 2, 1}, {2, 1, 0.5f}, {1.5f, 1, 3}};
  PhotometricOptions one_sweep;
  one_sweep.propagation_sweeps = 1;
  PhotometricRegistration registration(one_sweep);
  registration.setModel(model);
  ASSERT_EQ(registration.ratios(), model.colour_ratios);
  const CameraIntrinsics view = CameraIntrinsics::pinhole(64, 48, 50, 50, 31.5, 23.5);
  const cv::Mat live(48, 64, CV_8UC3, cv::Scalar::all(100)), ibr(48, 64, CV_8UC4, cv::Scalar::all(0)), depth(48, 64, CV_32F, 0.0f);
  registration.update(live, ibr, depth, cv::Mat(), synthetic::lookAt({0, 0, -5}, {0, 0, -10}), view);
  const auto& r = model.colour_ratios;
  const ColourRatio centre = (r[1] / 1 + r[2] / 1 + r[3] / 2 + r[4] / 2) / (1 + 1 + 0.5f + 0.5f);
  EXPECT_TRUE((registration.ratios()[0] - centre).norm() < 1e-6) << registration.ratios()[0].transpose();
  // Vertex 1's fan: 0 (already updated), 2 and 4.
  const float d12 = std::sqrt(2.0f), d14 = std::sqrt(5.0f);
  const ColourRatio one = (centre / 1 + r[2] / d12 + r[4] / d14) / (1 + 1 / d12 + 1 / d14);
  EXPECT_TRUE((registration.ratios()[1] - one).norm() < 1e-6) << registration.ratios()[1].transpose();
  EXPECT_EQ(registration.stats().measured, 0u);
  EXPECT_EQ(registration.stats().propagated, 5u);
}

TEST(PhotometricRegistration, RejectsBadOptionsModelsAndImages) {
  auto with = [](auto change) {
    PhotometricOptions o;
    change(o);
    return o;
  };
  EXPECT_THROW(PhotometricRegistration(with([](PhotometricOptions& o) { o.patch = 14; })), std::invalid_argument);
  EXPECT_THROW(PhotometricRegistration(with([](PhotometricOptions& o) { o.smoothing = 0; })), std::invalid_argument);
  EXPECT_THROW(PhotometricRegistration(with([](PhotometricOptions& o) { o.min_ratio = 2, o.max_ratio = 1; })), std::invalid_argument);
  EXPECT_THROW(PhotometricRegistration(with([](PhotometricOptions& o) { o.depth_tolerance = 0; })), std::invalid_argument);
  EXPECT_THROW(PhotometricRegistration(with([](PhotometricOptions& o) { o.propagation_sweeps = 0; })), std::invalid_argument);
  PhotometricRegistration registration;
  const cv::Mat live(48, 64, CV_8UC3), ibr(48, 64, CV_8UC4), depth(48, 64, CV_32F);
  const CameraIntrinsics view = CameraIntrinsics::pinhole(64, 48, 50, 50, 31.5, 23.5);
  EXPECT_THROW(registration.update(live, ibr, depth, cv::Mat(), WorldToCamera{}, view), std::logic_error);
  PlaneGrid grid = planeGrid(5);
  grid.model.colour_ratios.resize(3);
  EXPECT_THROW(registration.setModel(grid.model), std::invalid_argument);
  grid.model.colour_ratios.clear();
  grid.model.fans.clear();  // built from the triangles
  registration.setModel(grid.model);
  EXPECT_EQ(registration.ratios().size(), 25u);
  EXPECT_THROW(registration.update(live, live, depth, cv::Mat(), WorldToCamera{}, view), std::invalid_argument);
  EXPECT_THROW(registration.update(live, ibr, cv::Mat(48, 64, CV_8U), cv::Mat(), WorldToCamera{}, view), std::invalid_argument);
  EXPECT_THROW(registration.update(live, ibr, depth, cv::Mat(24, 32, CV_8U), WorldToCamera{}, view), std::invalid_argument);
  EXPECT_THROW(registration.update(live, ibr, depth, cv::Mat(), WorldToCamera{},
                                   CameraIntrinsics::pinhole(640, 480, 50, 50, 31.5, 23.5)),
               std::invalid_argument);
}

// The per-frame cost of the ROI steps at 640 x 480 (printed, not asserted: the machines are shared).
TEST(PhotometricRegistration, PerFrameCost) {
  using Clock = std::chrono::steady_clock;
  const CameraIntrinsics view = vgaView();
  const WorldToCamera pose = gridPose();
  auto median = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v[v.size() / 2];
  };
  const int default_threads = cv::getNumThreads();
  for (int threads : {default_threads, 1}) {
    cv::setNumThreads(threads);
    for (int n : {20, 51}) {
      const PlaneGrid grid = planeGrid(n);
      const Ibr ibr = renderIbr(grid, std::vector<ColourRatio>(grid.model.vertices.size(), ColourRatio::Ones()), pose, view);
      const cv::Mat live = liveFrom(ibr, [](int, int) { return ColourRatio(0.8f, 0.9f, 1.1f); });
      RoiCompositor compositor;
      PhotometricRegistration registration;
      registration.setModel(grid.model);
      cv::Mat out;
      std::vector<double> mask_ms, composite_ms, update_ms;
      for (int i = 0; i < 230; ++i) {
        const auto t0 = Clock::now();
        compositor.buildMask({objectOnTheGrid()}, pose, view);
        const auto t1 = Clock::now();
        compositor.composite(live, ibr.bgra, out);
        const auto t2 = Clock::now();
        registration.update(live, ibr.bgra, ibr.depth, compositor.mask(), pose, view);
        const auto t3 = Clock::now();
        if (i < 30) continue;  // warm-up
        mask_ms.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
        composite_ms.push_back(std::chrono::duration<double, std::milli>(t2 - t1).count());
        update_ms.push_back(std::chrono::duration<double, std::milli>(t3 - t2).count());
      }
      std::printf("640x480, %zu vertices (%zu measured), ROI %d px, blended box %dx%d: buildMask %.3f ms + composite %.3f ms; "
                  "update %.3f ms (medians of %zu, %d OpenCV threads)\n",
                  grid.model.vertices.size(), registration.stats().measured, cv::countNonZero(compositor.mask()),
                  compositor.blendBounds().width, compositor.blendBounds().height, median(mask_ms), median(composite_ms),
                  median(update_ms), update_ms.size(), cv::getNumThreads());
    }
  }
  cv::setNumThreads(default_threads);
}
