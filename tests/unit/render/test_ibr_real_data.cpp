// IBR quality on real calibrated stills: a T-3DM built offline from 2/3 of the views of
// templeRing and dino (every view with index % 3 == 2 held out, the split of the offline builder's
// test), each held-out view rendered at its ground-truth pose and scored against the photograph
// over the object's pixels only (the black background would inflate PSNR), for k = 1, 2, 3 with
// and without the visibility test, with the relative blending weights (the default) and the
// paper's. The table it prints is the one in docs/rendering.md.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <iostream>
#include <map>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "algo/capture/offline_build.h"
#include "algo/render/ibr_renderer.h"
#include "hal/camera/datasets/readers.h"
#include "tests/unit/render/gpu_test_support.h"
#include "tests/unit/support/shared_data.h"

using namespace diminish;
using diminish::test::sharedData;

namespace {

struct HeldOutView {
  PosedImage view;
  int dataset_index = 0;  // position in the par file (templeRing: 31..46 is the gantry's other configuration)
  cv::Mat object;         // CV_8U 255 on the object (photograph brighter than the black background)
};

// A photograph taken with the gantry in its other configuration, and which way up it fits its
// calibration: the view rendered from a model of the first configuration's training views,
// scored against the photograph as it is and turned by 180 degrees.
struct OrientationCheck {
  std::string name;
  int dataset_index = 0;
  double as_is_db = 0, turned_db = 0;
  bool turned() const { return turned_db > as_is_db; }
};

struct RealModel {
  std::vector<PosedImage> training;
  std::vector<HeldOutView> held_out;
  std::vector<OrientationCheck> orientation;
  OfflineResult built;
  std::string why_not;  // empty when the model is usable
};

// The object: grey above a threshold, opened so that isolated bright specks do not count. The
// "black" background is a cloth that reaches grey 20-35 in the templeRing photographs (a threshold
// of 20 takes large parts of it as object); 40 leaves it out and keeps the shadowed plaster.
cv::Mat objectMask(const cv::Mat& bgr) {
  cv::Mat grey, mask;
  cv::cvtColor(bgr, grey, cv::COLOR_BGR2GRAY);
  cv::threshold(grey, mask, 40, 255, cv::THRESH_BINARY);
  cv::morphologyEx(mask, mask, cv::MORPH_OPEN, cv::getStructuringElement(cv::MORPH_ELLIPSE, {5, 5}));
  return mask;
}

struct ViewScore {
  double psnr = 0;      // over object pixels the render covers (BGR, 8 bit)
  double coverage = 0;  // covered object pixels / object pixels
  int covered = 0;
};

ViewScore score(const RenderedView& render, const cv::Mat& photo, const cv::Mat& object) {
  ViewScore s;
  cv::Mat scored;
  cv::bitwise_and(render.coverage, object, scored);
  s.covered = cv::countNonZero(scored);
  s.coverage = double(s.covered) / std::max(1, cv::countNonZero(object));
  if (s.covered == 0) return s;
  cv::Mat diff;
  cv::absdiff(render.colour, photo, diff);
  diff.convertTo(diff, CV_32F);
  diff = diff.mul(diff);
  const cv::Scalar sum = cv::sum(diff.setTo(cv::Scalar::all(0), scored == 0));
  const double mse = (sum[0] + sum[1] + sum[2]) / (3.0 * s.covered);
  s.psnr = 10.0 * std::log10(255.0 * 255.0 / std::max(mse, 1e-10));
  return s;
}

// templeRing's views 32-47 were taken with the gantry in its other configuration: their cameras
// are rolled half a turn against views 1-31 (the set's README: such images "may appear to be
// upside-down", the calibration accounting for it). In the shared copy these photographs are
// turned by 180 degrees against their own calibration, so they are checked here: a model of the
// first configuration's training views is rendered at each such view's pose and the photograph
// is turned when it matches turned (by 3.5-10.5 dB on every one of them, measured). The check uses
// no held-out view to build anything, and it changes nothing when the photographs fit as they are.
std::vector<OrientationCheck> orientOtherConfiguration(std::vector<PosedImage>& views) {
  std::vector<OrientationCheck> checks;
  if (views.empty()) return checks;
  const Eigen::Vector3d first_x = views.front().pose.rotation.row(0).transpose();
  const auto other = [&](const PosedImage& v) { return v.pose.rotation.row(0).dot(first_x) < 0; };
  std::vector<PosedImage> reference;
  for (size_t i = 0; i < views.size(); ++i)
    if (!other(views[i]) && i % 3 != 2) reference.push_back(views[i]);
  bool any_other = false;
  for (const PosedImage& v : views) any_other = any_other || other(v);
  if (!any_other) return checks;
  const OfflineResult built = buildFromPosedImages(reference, CaptureOptions{});
  if (!built.message.empty()) return checks;
  IbrRenderer renderer;
  renderer.setModel(built.model);
  for (size_t i = 0; i < views.size(); ++i) {
    if (!other(views[i])) continue;
    const RenderedView render =
        renderModelAtPose(renderer, views[i].pose, views[i].intrinsics.withoutDistortion(), RenderSettings{});
    cv::Mat turned;
    cv::rotate(views[i].image, turned, cv::ROTATE_180);
    OrientationCheck check{views[i].name, int(i), score(render, views[i].image, objectMask(views[i].image)).psnr,
                           score(render, turned, objectMask(turned)).psnr};
    if (check.turned()) views[i].image = turned;
    checks.push_back(check);
  }
  return checks;
}

// Views with a par-file index above `last_index` are left out altogether (the diagnostic model of
// views 1-31 only).
std::unique_ptr<RealModel> buildModel(const std::string& folder, size_t last_index) {
  auto model = std::make_unique<RealModel>();
  const auto dataset = hal::readMiddlebury(folder);
  if (!dataset) {
    model->why_not = "not in the shared data: " + folder;
    return model;
  }
  std::vector<PosedImage> views;
  for (size_t i = 0; i < dataset->views.size() && i <= last_index; ++i) {
    PosedImage view;
    view.image = cv::imread(dataset->views[i].image_path.string(), cv::IMREAD_COLOR);
    view.intrinsics = *dataset->intrinsicsOf(i);
    view.pose = *dataset->views[i].ground_truth;
    view.name = dataset->views[i].name;
    if (view.image.empty()) {
      model->why_not = "cannot read " + dataset->views[i].image_path.string();
      return model;
    }
    views.push_back(std::move(view));
  }
  model->orientation = orientOtherConfiguration(views);
  for (size_t i = 0; i < views.size(); ++i) {
    if (i % 3 == 2) {
      HeldOutView held{std::move(views[i]), int(i), {}};
      held.object = objectMask(held.view.image);
      model->held_out.push_back(std::move(held));
    } else {
      model->training.push_back(std::move(views[i]));
    }
  }
  model->built = buildFromPosedImages(model->training, CaptureOptions{});
  model->why_not = model->built.message;
  return model;
}
// Each model is built once per process (the build is most of the test's time).
const RealModel& realModel(const std::string& name, size_t last_index = SIZE_MAX) {
  static std::map<std::pair<std::string, size_t>, std::unique_ptr<RealModel>> models;
  auto& slot = models[{name, last_index}];
  if (!slot) slot = buildModel(sharedData(name), last_index);
  return *slot;
}

struct Row {
  int k = 0;
  bool visibility = false;
  Weighting weighting = Weighting::Relative;
  std::vector<ViewScore> views;  // one per held-out view, in held_out order
};

double meanPsnr(const Row& row, int first_index = 0, int last_index = 1 << 30,
                const std::vector<HeldOutView>* held = nullptr) {
  double sum = 0;
  int n = 0;
  for (size_t i = 0; i < row.views.size(); ++i) {
    if (held && ((*held)[i].dataset_index < first_index || (*held)[i].dataset_index > last_index)) continue;
    if (row.views[i].covered == 0) continue;  // no colour to score: counted in the coverage
    sum += row.views[i].psnr;
    ++n;
  }
  return n ? sum / n : 0.0;
}

double meanCoverage(const Row& row, int first_index = 0, int last_index = 1 << 30,
                    const std::vector<HeldOutView>* held = nullptr) {
  double sum = 0;
  int n = 0;
  for (size_t i = 0; i < row.views.size(); ++i) {
    if (held && ((*held)[i].dataset_index < first_index || (*held)[i].dataset_index > last_index)) continue;
    sum += row.views[i].coverage;
    ++n;
  }
  return n ? sum / n : 0.0;
}

// Renders every held-out view for k = 1..3, visibility off / on, with the relative weights (the
// default), then k = 2, 3 with the paper's (k = 1 has one camera: the weighting changes nothing).
std::vector<Row> measure(const RealModel& model) {
  IbrRenderer renderer;
  renderer.setModel(model.built.model);
  std::vector<Row> rows;
  for (Weighting weighting : {Weighting::Relative, Weighting::Paper}) {
    for (int k = weighting == Weighting::Paper ? 2 : 1; k <= 3; ++k) {
      for (bool visibility : {false, true}) {
        RenderSettings settings;
        settings.k = k;
        settings.visibility = visibility;
        settings.weights.weighting = weighting;
        Row row{k, visibility, weighting, {}};
        for (const auto& held : model.held_out) {
          const RenderedView render =
              renderModelAtPose(renderer, held.view.pose, held.view.intrinsics.withoutDistortion(), settings);
          row.views.push_back(score(render, held.view.image, held.object));
        }
        rows.push_back(std::move(row));
      }
    }
  }
  return rows;
}

const Row& rowOf(const std::vector<Row>& rows, int k, bool visibility, Weighting weighting = Weighting::Relative) {
  for (const Row& row : rows)
    if (row.k == k && row.visibility == visibility && row.weighting == weighting) return row;
  throw std::logic_error("no such row");
}

void printTable(const std::string& name, const RealModel& model, const std::vector<Row>& rows) {
  std::cout << name << ": " << model.training.size() << " training views, " << model.held_out.size()
            << " held out, " << model.built.model.vertices.size() << " vertices, "
            << model.built.model.triangles.size() << " triangles\n";
  std::cout << "| dataset | k | weights | visibility | PSNR dB (object, covered) | coverage of the object |\n";
  std::cout << "|---|---|---|---|---|---|\n";
  for (const Row& row : rows) {
    char line[200];
    std::snprintf(line, sizeof line, "| %s | %d | %s | %s | %.2f | %.3f |\n", name.c_str(), row.k,
                  weightingName(row.weighting).c_str(), row.visibility ? "on" : "off", meanPsnr(row), meanCoverage(row));
    std::cout << line;
  }
}

class IbrRealData : public ::testing::Test {
 protected:
  void SetUp() override {
    const Result<void> current = test::gpuContext().makeCurrent();
    ASSERT_TRUE(current) << current.error();
  }
};

}  // namespace

// The photographs of the gantry's other configuration (templeRing views 32-47) are checked
// against their calibration before anything is built: each must fit clearly one way up.
TEST_F(IbrRealData, TempleRingPhotographsFitTheirCalibration) {
  const RealModel& model = realModel("templeRing");
  if (model.training.empty() && model.held_out.empty()) GTEST_SKIP() << model.why_not;
  ASSERT_TRUE(model.why_not.empty()) << model.why_not;
  ASSERT_EQ(model.orientation.size(), 16u) << "templeRing views 32-47 are rolled half a turn against views 1-31";
  int turned = 0;
  for (const OrientationCheck& c : model.orientation) {
    std::printf("  %s: %.2f dB as it is, %.2f dB turned 180 deg: %s\n", c.name.c_str(), c.as_is_db, c.turned_db,
                c.turned() ? "turned" : "as it is");
    EXPECT_GT(std::abs(c.turned_db - c.as_is_db), 2.0) << c.name << ": neither way up fits clearly";
    turned += c.turned();
  }
  std::printf("templeRing: %d of %zu photographs of the other gantry configuration turned by 180 degrees\n", turned,
              model.orientation.size());
}

TEST_F(IbrRealData, TempleRingHeldOutViews) {
  const RealModel& model = realModel("templeRing");
  if (model.training.empty() && model.held_out.empty()) GTEST_SKIP() << model.why_not;
  ASSERT_TRUE(model.why_not.empty()) << model.why_not;
  ASSERT_EQ(model.held_out.size(), 15u);
  const std::vector<Row> rows = measure(model);
  printTable("templeRing", model, rows);

  // Per gantry configuration (views 1-31, 32-47; indices are 0-based), and per view.
  const auto& held = model.held_out;
  for (const Row& row : rows) {
    std::printf("templeRing k=%d %-8s weights, visibility %-3s: views 1-31 %.2f dB / %.3f, views 32-47 %.2f dB / %.3f\n",
                row.k, weightingName(row.weighting).c_str(), row.visibility ? "on" : "off", meanPsnr(row, 0, 30, &held),
                meanCoverage(row, 0, 30, &held), meanPsnr(row, 31, 46, &held), meanCoverage(row, 31, 46, &held));
  }
  const Row& k1 = rowOf(rows, 1, false);
  const Row& k3 = rowOf(rows, 3, false);
  const Row& k3_paper = rowOf(rows, 3, false, Weighting::Paper);
  for (size_t i = 0; i < held.size(); ++i)
    std::printf("  %s: k=1 %.2f dB, k=3 %.2f dB, k=3 paper weights %.2f dB\n", held[i].view.name.c_str(), k1.views[i].psnr,
                k3.views[i].psnr, k3_paper.views[i].psnr);

  // Measured (docs/rendering.md): k = 3 beats k = 1 by 0.93 dB (21.91 vs 20.98) with visibility off,
  // 0.75 dB on (21.11 vs 20.36); 1.0 dB without templeR0030 too. With the paper's weights it does
  // not (20.88): templeR0030 is taken where templeR0001 was, k = 1 reproduces it at 39 dB, and the
  // paper's nearly flat weights average its neighbours in (25 dB); the relative weights keep 38.9.
  for (bool visibility : {false, true}) {
    SCOPED_TRACE(visibility ? "visibility on" : "visibility off");
    EXPECT_GT(meanPsnr(rowOf(rows, 3, visibility)), meanPsnr(rowOf(rows, 1, visibility)) + 0.5) << "k = 3 must beat k = 1";
    EXPECT_GT(meanPsnr(rowOf(rows, 3, visibility)), meanPsnr(rowOf(rows, 3, visibility, Weighting::Paper)) + 0.5)
        << "the relative weights must beat the paper's at k = 3";
  }
  for (const Row& row : rows) {
    SCOPED_TRACE("k=" + std::to_string(row.k) + " " + weightingName(row.weighting) +
                 (row.visibility ? " visibility on" : " visibility off"));
    EXPECT_GT(meanCoverage(row), 0.95);  // measured 0.973-0.976
    EXPECT_GT(meanPsnr(row), 19.0);      // measured 20.36-21.91: a misregistered render falls to 9-13 dB
  }
}

TEST_F(IbrRealData, TempleRingFirstConfigurationOnly) {
  const RealModel& model = realModel("templeRing", 30);
  if (model.training.empty() && model.held_out.empty()) GTEST_SKIP() << model.why_not;
  ASSERT_TRUE(model.why_not.empty()) << model.why_not;
  const std::vector<Row> rows = measure(model);
  printTable("templeRing views 1-31", model, rows);
  for (const Row& row : rows) EXPECT_GT(meanCoverage(row), 0.92);  // measured 0.962-0.966
}

TEST_F(IbrRealData, DinoIsReported) {
  const RealModel& model = realModel("dino");
  if (model.training.empty() && model.held_out.empty()) GTEST_SKIP() << model.why_not;
  ASSERT_TRUE(model.why_not.empty()) << model.why_not;
  EXPECT_TRUE(model.orientation.empty()) << "dino has one gantry configuration";
  const std::vector<Row> rows = measure(model);
  printTable("dino", model, rows);
  for (bool visibility : {false, true}) {
    SCOPED_TRACE(visibility ? "visibility on" : "visibility off");
    EXPECT_GT(meanPsnr(rowOf(rows, 3, visibility)), meanPsnr(rowOf(rows, 1, visibility)) + 1.0)
        << "k = 3 must beat k = 1";  // measured 27.24 vs 25.05 (off), 26.76 vs 24.99 (on)
  }
  for (const Row& row : rows) {
    SCOPED_TRACE("k=" + std::to_string(row.k) + " " + weightingName(row.weighting) +
                 (row.visibility ? " visibility on" : " visibility off"));
    EXPECT_GT(meanCoverage(row), 0.92);  // measured 0.960-0.962
    EXPECT_GT(meanPsnr(row), 23.0);      // measured 24.99-27.24
  }
}
