// remapBilinear (algo/core/remap_bilinear.h) against cv::remap, bit for bit: undistortion maps of
// a strongly distorted lens (its edges sample outside the image) and random maps.
#include <gtest/gtest.h>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "algo/core/remap_bilinear.h"

using namespace diminish;

namespace {

void expectSameAsCvRemap(const cv::Mat& src, const cv::Mat& map1, const cv::Mat& map2, const char* what) {
  cv::Mat ours, theirs;
  remapBilinear(src, ours, map1, map2);
  cv::remap(src, theirs, map1, map2, cv::INTER_LINEAR, cv::BORDER_CONSTANT);
  ASSERT_EQ(ours.size(), theirs.size()) << what;
  ASSERT_EQ(ours.type(), theirs.type()) << what;
  EXPECT_EQ(cv::norm(ours, theirs, cv::NORM_INF), 0) << what << ", " << src.channels() << " channels";
}

}  // namespace

TEST(RemapBilinear, IsCvRemapBitForBit) {
  const cv::Size size(160, 120);
  const cv::Matx33d k(150, 0, 81.5, 0, 148, 58.25, 0, 0, 1);
  cv::Mat undistort1, undistort2;
  cv::initUndistortRectifyMap(k, cv::Vec4d(-0.45, 0.2, 0.01, -0.005), cv::noArray(), k, size, CV_16SC2, undistort1,
                              undistort2);
  cv::Mat random_x(size, CV_32F), random_y(size, CV_32F), random1, random2;
  cv::RNG rng(11);
  rng.fill(random_x, cv::RNG::UNIFORM, -3, size.width + 3);
  rng.fill(random_y, cv::RNG::UNIFORM, -3, size.height + 3);
  cv::convertMaps(random_x, random_y, random1, random2, CV_16SC2);
  for (const int type : {CV_8UC1, CV_8UC3, CV_8UC4}) {
    cv::Mat src(size, type);
    rng.fill(src, cv::RNG::UNIFORM, 0, 256);
    expectSameAsCvRemap(src, undistort1, undistort2, "undistortion maps");
    expectSameAsCvRemap(src, random1, random2, "random maps");
  }
}

TEST(RemapBilinear, KeepsItsOutputAndRefusesWhatItCannotRemap) {
  cv::Mat map_x(40, 50, CV_32F), map_y(40, 50, CV_32F), map1, map2;
  for (int y = 0; y < 40; ++y)
    for (int x = 0; x < 50; ++x) map_x.at<float>(y, x) = x + 0.25f, map_y.at<float>(y, x) = y + 0.5f;
  cv::convertMaps(map_x, map_y, map1, map2, CV_16SC2);
  cv::Mat src(40, 50, CV_8UC3, cv::Scalar(10, 20, 30)), dst;
  remapBilinear(src, dst, map1, map2);
  const uchar* kept = dst.data;
  remapBilinear(src, dst, map1, map2);
  EXPECT_EQ(dst.data, kept);
  cv::Mat floats(40, 50, CV_32F);
  EXPECT_THROW(remapBilinear(floats, dst, map1, map2), std::invalid_argument);
  EXPECT_THROW(remapBilinear(src, dst, map_x, map_y), std::invalid_argument);
  EXPECT_THROW(remapBilinear(src, src, map1, map2), std::invalid_argument);
}
