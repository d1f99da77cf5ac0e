// SubPixelCorners (algo/core/subpixel_corners.h) against cv::cornerSubPix, on the corners of a
// blurred, rotated chequerboard and on random texture.
#include <cmath>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "algo/core/subpixel_corners.h"

using namespace diminish;

namespace {

// A chequerboard of 24-pixel squares turned by 20 degrees about (160, 120), blurred; its inner
// corners go to `corners`.
cv::Mat chequerboard(std::vector<cv::Point2f>& corners) {
  cv::Mat board(240, 320, CV_8U);
  const double angle = 20 * CV_PI / 180, c = std::cos(angle), s = std::sin(angle), side = 24;
  for (int y = 0; y < board.rows; ++y)
    for (int x = 0; x < board.cols; ++x) {
      int bright = 0;  // of 8x8 samples over the pixel's square, so that the edges lie where they are
      for (int sy = 0; sy < 8; ++sy)
        for (int sx = 0; sx < 8; ++sx) {
          const double px = x - 160 + (sx + 0.5) / 8 - 0.5, py = y - 120 + (sy + 0.5) / 8 - 0.5;
          const double u = c * px + s * py, v = -s * px + c * py;
          bright += (int(std::floor(u / side)) + int(std::floor(v / side))) & 1;
        }
      board.at<uchar>(y, x) = uchar(std::lround(40 + 170.0 * bright / 64));
    }
  cv::GaussianBlur(board, board, cv::Size(5, 5), 1.2);
  for (int i = -3; i <= 3; ++i)
    for (int j = -2; j <= 2; ++j)
      corners.emplace_back(float(160 + c * i * side - s * j * side), float(120 + s * i * side + c * j * side));
  return board;
}

}  // namespace

TEST(SubPixelCorners, FindWhatCvCornerSubPixFinds) {
  std::vector<cv::Point2f> truth;
  const cv::Mat board = chequerboard(truth);
  cv::Mat texture(240, 320, CV_8U);
  cv::RNG(5).fill(texture, cv::RNG::UNIFORM, 0, 256);
  cv::GaussianBlur(texture, texture, cv::Size(7, 7), 2.0);
  SubPixelCorners refiner;
  for (const cv::Mat& image : {board, texture}) {
    std::vector<cv::Point2f> start;
    cv::RNG rng(9);
    for (const cv::Point2f& p : truth) start.emplace_back(p.x + rng.uniform(-1.5f, 1.5f), p.y + rng.uniform(-1.5f, 1.5f));
    std::vector<cv::Point2f> ours = start, theirs = start;
    refiner.refine(image, ours, 4, 20, 0.01);
    cv::cornerSubPix(image, theirs, cv::Size(4, 4), cv::Size(-1, -1),
                     cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 20, 0.01));
    for (size_t i = 0; i < start.size(); ++i) {
      EXPECT_LT(cv::norm(ours[i] - theirs[i]), 0.01) << i << ": " << ours[i] << " against " << theirs[i];
      if (image.data == board.data) EXPECT_LT(cv::norm(ours[i] - truth[i]), 0.1) << i;
    }
  }
}

TEST(SubPixelCorners, LeaveWhatHasNoCornerAndRefuseATooSmallImage) {
  cv::Mat flat(60, 60, CV_8U, cv::Scalar(128));
  std::vector<cv::Point2f> corners{{30.25f, 29.5f}};
  SubPixelCorners refiner;
  refiner.refine(flat, corners, 4, 20, 0.01);
  EXPECT_EQ(corners[0], cv::Point2f(30.25f, 29.5f));  // no gradient: no move
  cv::Mat tiny(12, 12, CV_8U, cv::Scalar(0));
  EXPECT_THROW(refiner.refine(tiny, corners, 4, 20, 0.01), std::invalid_argument);
  std::vector<cv::Point2f> none;
  EXPECT_NO_THROW(refiner.refine(tiny, none, 4, 20, 0.01));
}
