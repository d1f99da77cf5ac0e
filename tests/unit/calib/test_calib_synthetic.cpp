// Calibration on boards rendered by the synthetic generator through a camera with known
// intrinsics and distortion: each pattern kind recovers them within a bound; the error cases.
#include <chrono>
#include <iostream>

#include <gtest/gtest.h>

#include "algo/calib/calibration_session.h"
#include "tests/unit/calib/synthetic_boards.h"

namespace diminish::calib {
namespace {

using test::boardPose;
using test::boardScene;
using test::installerPoses;
using test::maxModelErrorPx;
using test::syntheticCamera;

struct Recovered {
  CalibrationOutcome outcome;
  size_t rendered = 0, found = 0;
  cv::Mat covered;  // CoverageMap cells of the views
};

enum class Renderer { Generator, Warp };

// Renders the board through syntheticCamera() from each pose and calibrates from the renders.
// Generator: tools/synth's ray caster (one ray per pixel, ~1 s a view); Warp: WarpRenderer.
Recovered calibrateRendered(const PatternSpec& spec, const std::vector<WorldToCamera>& poses, Renderer renderer,
                            double noise = 1.0) {
  const CameraIntrinsics camera = syntheticCamera();
  const test::BoardScene board = boardScene(spec);
  SessionOptions options;
  options.pattern = spec;
  options.select_views = false;
  CalibrationSession session(options);
  Recovered r;
  synth::RenderOptions render;
  render.supersampling = 1;
  render.noise_sigma = noise;
  const test::WarpRenderer warp(camera);
  for (size_t i = 0; i < poses.size(); ++i) {
    render.seed = unsigned(i + 1);
    const cv::Mat image = renderer == Renderer::Generator ? synth::renderView(board.scene, camera, poses[i], render)
                                                          : warp.render(board.scene, poses[i], noise, unsigned(i + 1));
    r.found += session.feed(image, "view" + std::to_string(i)).found;
    ++r.rendered;
  }
  r.outcome = session.finish();
  CoverageMap coverage(cv::Size(camera.width, camera.height));
  for (const CalibrationView& v : session.views()) coverage.add(v.image_points);
  r.covered = coverage.cells().clone();
  return r;
}

void expectRecovered(const Recovered& r, const char* what, double focal_bound, double centre_bound_px, double model_bound_px) {
  const CameraIntrinsics truth = syntheticCamera();
  ASSERT_TRUE(r.outcome.ok()) << what << ": " << r.outcome.message;
  const CalibrationReport& report = *r.outcome.report;
  const CameraIntrinsics& k = report.intrinsics;
  const double model_error = maxModelErrorPx(truth, k, r.covered);
  const double whole_image_error = maxModelErrorPx(truth, k);
  std::cout << what << ": board found in " << r.found << " of " << r.rendered << " renders\n" << report.text();
  std::printf("%s vs truth: fx %+.2f%%  fy %+.2f%%  cx %+.2f px  cy %+.2f px  k1 %+.4f  k2 %+.4f  model error %.3f px where the board was seen, %.3f px over the whole image\n", what,
              100 * (k.fx / truth.fx - 1), 100 * (k.fy / truth.fy - 1), k.cx - truth.cx, k.cy - truth.cy,
              k.distortion[0] - truth.distortion[0], k.distortion[1] - truth.distortion[1], model_error, whole_image_error);
  EXPECT_NEAR(k.fx / truth.fx, 1.0, focal_bound) << what;
  EXPECT_NEAR(k.fy / truth.fy, 1.0, focal_bound) << what;
  EXPECT_NEAR(k.cx, truth.cx, centre_bound_px) << what;
  EXPECT_NEAR(k.cy, truth.cy, centre_bound_px) << what;
  EXPECT_LT(model_error, model_bound_px) << what;
  // The stated uncertainty covers the actual error (3 sigma, jackknife or OpenCV's).
  EXPECT_LT(std::abs(k.fx - truth.fx), 3 * std::max({report.sigma_fx, report.jackknife_fx, 0.5})) << what;
}

TEST(SyntheticBoards, ChessboardFromTheGeneratorRecoversIntrinsicsAndDistortion) {
  const PatternSpec spec{PatternKind::Chessboard, 9, 6, 25.0};
  const Recovered r = calibrateRendered(spec, installerPoses(360), Renderer::Generator);
  EXPECT_GE(r.found, 12u);
  expectRecovered(r, "chessboard 9x6 (generator)", 0.005, 2.5, 2.5);
  EXPECT_LT(r.outcome.report->rms_px, 0.5);
  EXPECT_NE(r.outcome.report->verdict, Verdict::Redo) << r.outcome.report->reason;
}

TEST(SyntheticBoards, WarpRendererAgreesWithTheGenerator) {
  // The fast renderer the other tests use draws the board where the ray caster does.
  const PatternSpec spec{PatternKind::Chessboard, 9, 6, 25.0};
  const test::BoardScene board = boardScene(spec);
  const CameraIntrinsics camera = syntheticCamera();
  const WorldToCamera pose = boardPose(360, 25, -20, 60, -40);
  synth::RenderOptions render;
  render.supersampling = 2;
  const PatternDetection a = detectPattern(synth::renderView(board.scene, camera, pose, render), spec);
  const PatternDetection b = detectPattern(test::WarpRenderer(camera).render(board.scene, pose), spec);
  ASSERT_TRUE(a.found && b.found);
  double worst = 0;
  for (size_t i = 0; i < a.image_points.size(); ++i) worst = std::max(worst, double(cv::norm(a.image_points[i] - b.image_points[i])));
  EXPECT_LT(worst, 0.25);
}

TEST(SyntheticBoards, ChessboardRecoversIntrinsicsAndDistortion) {
  const PatternSpec spec{PatternKind::Chessboard, 9, 6, 25.0};
  const Recovered r = calibrateRendered(spec, installerPoses(360), Renderer::Warp);
  EXPECT_GE(r.found, 12u);
  expectRecovered(r, "chessboard 9x6", 0.004, 2.0, 1.5);
  EXPECT_EQ(r.outcome.report->verdict, Verdict::Good) << r.outcome.report->reason;
}

TEST(SyntheticBoards, CharucoRecoversIntrinsics) {
  const PatternSpec spec{PatternKind::Charuco, 9, 7, 25.0, 18.0, "DICT_4X4_50"};
  const Recovered r = calibrateRendered(spec, installerPoses(360), Renderer::Warp);
  EXPECT_GE(r.found, 12u);
  expectRecovered(r, "charuco 9x7", 0.006, 3.0, 2.5);
}

TEST(SyntheticBoards, SymmetricCirclesRecoverIntrinsics) {
  const PatternSpec spec{PatternKind::Circles, 7, 6, 30.0};
  const Recovered r = calibrateRendered(spec, installerPoses(360), Renderer::Warp);
  EXPECT_GE(r.found, 12u);
  expectRecovered(r, "circles 7x6", 0.004, 2.0, 1.5);
}

TEST(SyntheticBoards, AsymmetricCirclesRecoverIntrinsics) {
  const PatternSpec spec{PatternKind::AsymmetricCircles, 4, 11, 20.0};
  const Recovered r = calibrateRendered(spec, installerPoses(360), Renderer::Warp);
  EXPECT_GE(r.found, 12u);
  expectRecovered(r, "acircles 4x11", 0.004, 2.0, 1.5);
}

TEST(SyntheticBoards, BoardFacingTheCameraTheSameWayLooksAlike) {
  // The board slid around the image but never tilted: the focal length is not determined.
  const PatternSpec spec{PatternKind::Chessboard, 9, 6, 25.0};
  std::vector<WorldToCamera> poses;
  for (double x : {-40.0, 0.0, 40.0})
    for (double y : {-30.0, 30.0}) poses.push_back(boardPose(360, 0, 0, x, y));
  const Recovered r = calibrateRendered(spec, poses, Renderer::Warp);
  EXPECT_EQ(r.found, poses.size());
  EXPECT_EQ(r.outcome.error, CalibrationError::ViewsAlike) << r.outcome.message;
}

TEST(SyntheticBoards, LiveSelectionKeepsOnlyNewViewsAndSaysWhenEnough) {
  // A slow hand-held sweep: 4 frames at every place, so most frames repeat a kept view.
  const PatternSpec spec{PatternKind::Chessboard, 9, 6, 25.0};
  std::vector<WorldToCamera> poses;
  for (const WorldToCamera& p : installerPoses(360))
    for (int repeat = 0; repeat < 3; ++repeat) poses.push_back(p);
  const CameraIntrinsics camera = syntheticCamera();
  const test::BoardScene board = boardScene(spec);
  SessionOptions options;
  options.pattern = spec;
  options.selection.enough_views = 8;
  CalibrationSession session(options);
  const test::WarpRenderer warp(camera);
  std::vector<cv::Mat> rendered;
  size_t rejected_as_alike = 0;
  bool said_enough_before_end = false;
  for (size_t i = 0; i < poses.size(); ++i) {
    if (i % 3 == 0) {
      rendered.push_back(warp.render(board.scene, poses[i], 1.0, unsigned(i + 1)));
    }
    const FeedResult f = session.feed(rendered.back(), "frame" + std::to_string(i));
    if (f.found && !f.accepted) {
      ++rejected_as_alike;
      EXPECT_NE(f.reason.find("like a view already kept"), std::string::npos) << f.reason;
    }
    if (session.progress().enough && i + 1 < poses.size()) said_enough_before_end = true;
  }
  const CalibrationProgress& p = session.progress();
  std::cout << "live selection: " << p.frames << " frames, board in " << p.found << ", kept " << p.accepted << ", coverage "
            << p.coverage << ", angles span " << p.tilt_spread_deg << " deg, enough " << p.enough << " (" << p.hint << ")\n";
  EXPECT_GE(rejected_as_alike, 2 * p.accepted - 2);  // the repeats
  EXPECT_LE(p.accepted, p.found / 3 + 1);
  EXPECT_GE(p.accepted, 8u);
  EXPECT_TRUE(said_enough_before_end || p.enough) << p.hint;
  EXPECT_TRUE(session.finish().ok());
}

TEST(SyntheticBoards, LiveSelectionHintsWhatIsMissing) {
  const PatternSpec spec{PatternKind::Chessboard, 9, 6, 25.0};
  const CameraIntrinsics camera = syntheticCamera();
  const test::BoardScene board = boardScene(spec);
  SessionOptions options;
  options.pattern = spec;
  CalibrationSession session(options);
  session.feed(test::WarpRenderer(camera).render(board.scene, boardPose(360, 0, 0)), "front");
  const CalibrationProgress& p = session.progress();
  EXPECT_EQ(p.accepted, 1u);
  EXPECT_FALSE(p.enough);
  EXPECT_NE(p.hint.find("more views"), std::string::npos) << p.hint;
  EXPECT_NE(p.hint.find("tilt"), std::string::npos) << p.hint;
  EXPECT_EQ(session.finish().error, CalibrationError::TooFewViews);
}

TEST(PatternDrawing, FlatBoardsAreFoundWithEveryPoint) {
  for (const PatternSpec& spec : {PatternSpec{PatternKind::Chessboard, 9, 6, 25.0}, PatternSpec{PatternKind::Charuco, 5, 4, 30.0},
                                  PatternSpec{PatternKind::Circles, 6, 6, 30.0}, PatternSpec{PatternKind::AsymmetricCircles, 4, 11, 20.0}}) {
    cv::Point2d origin;
    const double ppm = 2.0;
    const cv::Mat picture = drawPattern(spec, ppm, 40, &origin);
    const PatternDetection d = detectPattern(picture, spec);
    ASSERT_TRUE(d.found) << spec.describe();
    EXPECT_EQ(d.image_points.size(), spec.pointCount()) << spec.describe();
    // Up to the board's symmetry, the points are where the drawing put them: compare the
    // pairwise distances, which no rotation or flip changes.
    double worst = 0;
    for (size_t i = 0; i < d.image_points.size(); ++i) {
      const size_t j = (i * 7 + 3) % d.image_points.size();
      const double image = cv::norm(d.image_points[i] - d.image_points[j]);
      const double board = cv::norm(d.board_points[i] - d.board_points[j]) * ppm;
      worst = std::max(worst, std::abs(image - board));
    }
    EXPECT_LT(worst, 0.5) << spec.describe();
  }
}

TEST(PatternSpecs, BadSpecsAreRefusedWithAReason) {
  EXPECT_NE(PatternSpec({PatternKind::Chessboard, 1, 6, 25.0}).validationError(), "");
  EXPECT_NE(PatternSpec({PatternKind::Chessboard, 9, 6, 0.0}).validationError(), "");
  EXPECT_NE(PatternSpec({PatternKind::Charuco, 9, 7, 25.0, 30.0}).validationError().find("smaller"), std::string::npos);
  EXPECT_NE(PatternSpec({PatternKind::Charuco, 9, 7, 25.0, 0.0, "DICT_9X9"}).validationError().find("dictionary"), std::string::npos);
  EXPECT_THROW(CalibrationSession(SessionOptions{PatternSpec{PatternKind::Circles, 2, 2, 10.0}}), std::invalid_argument);
  EXPECT_EQ(parsePatternSize("9x6"), cv::Size(9, 6));
  EXPECT_FALSE(parsePatternSize("9x"));
  EXPECT_FALSE(parsePatternSize("9x6x2"));
  EXPECT_FALSE(parsePatternSize("-3x6"));
  EXPECT_EQ(patternKindFromName("acircles"), PatternKind::AsymmetricCircles);
  EXPECT_FALSE(patternKindFromName("dots"));
}

TEST(PatternSpec, ParsesTheOneStringFormTheDaemonUses) {
  const Result<PatternSpec> spec = parsePatternSpec("charuco:7x5:30");
  ASSERT_TRUE(spec.ok()) << spec.error();
  EXPECT_EQ(spec->kind, PatternKind::Charuco);
  EXPECT_EQ(spec->columns, 7);
  EXPECT_EQ(spec->rows, 5);
  EXPECT_DOUBLE_EQ(spec->spacing_mm, 30);
  for (const char* bad : {"hexagon", "hexagons:9x6:25", "chessboard:9x6", "chessboard:9x:25", "chessboard:9x6:", "chessboard:9x6:25mm",
                          "chessboard:0x6:25"}) {
    const Result<PatternSpec> r = parsePatternSpec(bad);
    EXPECT_FALSE(r.ok()) << bad;
    EXPECT_NE(r.error().find("KIND:COLUMNSxROWS:SPACING_MM"), std::string::npos) << bad << ": " << r.error();
  }
  // Well formed but unusable: the spec's own validation says why.
  EXPECT_NE(parsePatternSpec("chessboard:9x6:-3").error().find("positive"), std::string::npos);
}

}  // namespace
}  // namespace diminish::calib
