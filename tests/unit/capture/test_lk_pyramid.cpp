// LkPyramid (algo/capture/feature_tracking.h) and its filters (algo/core/pyramid_filters.h)
// against what OpenCV computes: cv::pyrDown, cv::buildOpticalFlowPyramid (images, Scharr
// derivatives and the borders around both), bit for bit, and that a rebuild keeps its buffers;
// LucasKanade (algo/core/lucas_kanade.h) against cv::calcOpticalFlowPyrLK on real frames.
#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

#include "algo/capture/feature_tracking.h"
#include "algo/core/lucas_kanade.h"
#include "algo/core/pyramid_filters.h"
#include "tests/unit/diminish/test_tracking_data.h"

using namespace diminish;

namespace {

cv::Mat randomGrey(cv::Size size, uint64_t seed) {
  cv::Mat grey(size, CV_8U);
  cv::RNG(seed).fill(grey, cv::RNG::UNIFORM, 0, 256);
  cv::GaussianBlur(grey, grey, cv::Size(5, 5), 1.0);  // some structure, as camera images have
  return grey;
}

// The view with its border around it.
cv::Mat withBorder(const cv::Mat& view, int border) {
  cv::Mat whole = view;
  whole.adjustROI(border, border, border, border);
  return whole;
}

bool same(const cv::Mat& a, const cv::Mat& b) {
  return a.size() == b.size() && a.type() == b.type() && cv::norm(a, b, cv::NORM_INF) == 0;
}

}  // namespace

TEST(PyramidFilters, PyramidDownIsCvPyrDown) {
  std::vector<int> scratch;
  for (const cv::Size size : {cv::Size(640, 480), cv::Size(37, 11), cv::Size(3, 3), cv::Size(4, 7), cv::Size(81, 60)}) {
    const cv::Mat grey = randomGrey(size, uint64_t(size.area()));
    cv::Mat theirs, ours((size.height + 1) / 2, (size.width + 1) / 2, CV_8U);
    cv::pyrDown(grey, theirs);
    pyramidDown(grey, ours, scratch);
    EXPECT_TRUE(same(ours, theirs)) << size;
  }
  cv::Mat tiny(2, 8, CV_8U), out(1, 4, CV_8U), wrong(5, 5, CV_8U);
  EXPECT_THROW(pyramidDown(tiny, out, scratch), std::invalid_argument);
  EXPECT_THROW(pyramidDown(randomGrey({12, 12}, 1), wrong, scratch), std::invalid_argument);
}

TEST(PyramidFilters, BordersAreCopyMakeBordersAndARefusedSurroundIsSaid) {
  const cv::Mat grey = randomGrey({30, 20}, 4);
  cv::Mat whole(20 + 2 * 6, 30 + 2 * 6, CV_8U, cv::Scalar(7));
  cv::Mat view = whole(cv::Rect(6, 6, 30, 20));
  grey.copyTo(view);
  fillBorderReflect101(view, 6);
  cv::Mat theirs;
  cv::copyMakeBorder(grey, theirs, 6, 6, 6, 6, cv::BORDER_REFLECT_101);
  EXPECT_TRUE(same(whole, theirs));
  cv::Mat deriv_whole(whole.size(), CV_16SC2, cv::Scalar(9, 9));
  cv::Mat deriv = deriv_whole(cv::Rect(6, 6, 30, 20));
  deriv.setTo(cv::Scalar(1, 2));
  fillBorderZero(deriv, 6);
  cv::copyMakeBorder(deriv.clone(), theirs, 6, 6, 6, 6, cv::BORDER_CONSTANT, cv::Scalar(0, 0));
  EXPECT_TRUE(same(deriv_whole, theirs));
  cv::Mat alone = grey.clone();
  EXPECT_THROW(fillBorderReflect101(alone, 1), std::invalid_argument);  // nothing around it
  EXPECT_THROW(fillBorderReflect101(view, 7), std::invalid_argument);   // more than there is
}

TEST(LkPyramid, IsWhatBuildOpticalFlowPyramidBuilds) {
  for (const auto& [size, window, levels] : {std::tuple{cv::Size(640, 480), 21, 4}, std::tuple{cv::Size(384, 288), 17, 3},
                                             std::tuple{cv::Size(101, 77), 21, 4}, std::tuple{cv::Size(15, 15), 21, 4}}) {
    const cv::Mat grey = randomGrey(size, uint64_t(size.width + window));
    CaptureOptions options;
    options.lk_window_px = window;
    options.lk_levels = levels;
    LkPyramid ours;
    ours.build(grey, options);
    std::vector<cv::Mat> theirs;
    cv::buildOpticalFlowPyramid(grey, theirs, cv::Size(window, window), levels, true);
    ASSERT_EQ(ours.levels.size(), theirs.size()) << size;
    EXPECT_EQ(ours.size, size);
    for (size_t i = 0; i < theirs.size(); ++i) {
      EXPECT_TRUE(same(ours.levels[i], theirs[i])) << size << " level entry " << i;
      if (size.width > window) {  // what LK reads past the image too
        EXPECT_TRUE(same(withBorder(ours.levels[i], window), withBorder(theirs[i], window))) << size << " border " << i;
      }
    }
  }
}

TEST(LkPyramid, ARebuildOfTheSameSizeKeepsItsBuffers) {
  CaptureOptions options;
  LkPyramid pyramid;
  pyramid.build(randomGrey({320, 240}, 1), options);
  std::vector<const uchar*> data;
  for (const cv::Mat& level : pyramid.levels) data.push_back(level.data);
  const cv::Mat next = randomGrey({320, 240}, 2);
  pyramid.build(next, options);
  ASSERT_EQ(pyramid.levels.size(), data.size());
  for (size_t i = 0; i < data.size(); ++i) EXPECT_EQ(pyramid.levels[i].data, data[i]) << i;
  EXPECT_TRUE(same(pyramid.levels[0], next));
  // The derivatives' zero border is filled once, when its buffer is made: still OpenCV's.
  std::vector<cv::Mat> theirs;
  cv::buildOpticalFlowPyramid(next, theirs, cv::Size(options.lk_window_px, options.lk_window_px), options.lk_levels, true);
  ASSERT_EQ(theirs.size(), pyramid.levels.size());
  for (size_t i = 0; i < theirs.size(); ++i)
    EXPECT_TRUE(same(withBorder(pyramid.levels[i], options.lk_window_px), withBorder(theirs[i], options.lk_window_px))) << i;
}

TEST(LucasKanade, TracksWhatCalcOpticalFlowPyrLkTracks) {
  const test::CubeVideo video = test::loadCubeVideo();
  if (!video.why_not.empty()) GTEST_SKIP() << video.why_not;
  for (const auto& [first, second, window, levels] : {std::tuple{20, 22, 21, 4}, std::tuple{40, 41, 17, 3},
                                                      std::tuple{60, 64, 21, 3}}) {
    cv::Mat a_buffer, b_buffer;
    const cv::Mat& a = greyOf(video.frames[size_t(first)], a_buffer);
    const cv::Mat& b = greyOf(video.frames[size_t(second)], b_buffer);
    std::vector<cv::Point2f> points;
    cv::goodFeaturesToTrack(a, points, 300, 0.01, 6);
    points.emplace_back(-40.0f, 10.0f);  // far outside: refused by both
    points.emplace_back(float(a.cols) + 30.0f, 5.0f);
    std::vector<cv::Mat> pa, pb;
    cv::buildOpticalFlowPyramid(a, pa, cv::Size(window, window), levels, true);
    cv::buildOpticalFlowPyramid(b, pb, cv::Size(window, window), levels, true);
    std::vector<cv::Point2f> theirs = points, ours = points;
    std::vector<uchar> their_status, our_status(points.size());
    std::vector<float> their_error, our_error(points.size());
    cv::calcOpticalFlowPyrLK(pa, pb, points, theirs, their_status, their_error, cv::Size(window, window), levels,
                             cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 30, 0.01),
                             cv::OPTFLOW_USE_INITIAL_FLOW);
    LucasKanadeOptions options;
    options.window = window;
    LucasKanade(options).track(pa, pb, levels, points.data(), ours.data(), our_status.data(), our_error.data(),
                               points.size());
    size_t same_status = 0, tracked = 0;
    for (size_t i = 0; i < points.size(); ++i) {
      same_status += our_status[i] == their_status[i];
      if (!our_status[i] || !their_status[i]) continue;
      ++tracked;
      EXPECT_LT(cv::norm(ours[i] - theirs[i]), 0.01) << "frames " << first << "-" << second << ", point " << i;
      EXPECT_NEAR(our_error[i], their_error[i], 0.01) << i;
    }
    // The same points refused (the sums' order differs, so a point at a threshold may not).
    EXPECT_GE(same_status, points.size() - 2) << "frames " << first << "-" << second;
    EXPECT_GT(tracked, points.size() / 2);
    EXPECT_FALSE(our_status[points.size() - 1]);
    EXPECT_FALSE(our_status[points.size() - 2]);
  }
}

TEST(LucasKanade, RefusesAPyramidWithoutItsBorder) {
  const cv::Mat grey = randomGrey({120, 90}, 3);
  std::vector<cv::Mat> pyramid;
  cv::buildOpticalFlowPyramid(grey, pyramid, cv::Size(9, 9), 2, true);
  std::vector<cv::Point2f> from{{60, 45}}, to = from;
  std::vector<uchar> status(1);
  std::vector<float> error(1);
  LucasKanadeOptions options;
  options.window = 21;  // wider than the pyramid's border of 9
  EXPECT_THROW(LucasKanade(options).track(pyramid, pyramid, 2, from.data(), to.data(), status.data(), error.data(), 1),
               std::invalid_argument);
  options.window = 9;
  LucasKanade(options).track(pyramid, pyramid, 2, from.data(), to.data(), status.data(), error.data(), 1);
  EXPECT_EQ(status[0], 1);
  EXPECT_LT(cv::norm(to[0] - from[0]), 1e-3);  // an image tracked into itself stays put
}
