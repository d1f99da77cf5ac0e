// SobelProducts (algo/core/sobel_products.h) against cv::Sobel and cv::multiply.
#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "algo/core/sobel_products.h"

using namespace diminish;

TEST(SobelProducts, ComputeWhatOpenCvsSobelAndMultiplyCompute) {
  cv::RNG rng(7);
  SobelProducts products;
  const float scale = 1.0f / (4.0f * 3.0f * 255.0f);  // Harris's, in the tracker
  for (const cv::Size size : {cv::Size(640, 480), cv::Size(37, 11), cv::Size(2, 2), cv::Size(3, 40)}) {
    cv::Mat grey(size, CV_8U);
    rng.fill(grey, cv::RNG::UNIFORM, 0, 256);
    const cv::Mat view = size.width > 4 ? grey(cv::Rect(1, 1, size.width - 2, size.height - 2)) : grey;
    for (const cv::Mat& image : {grey, view}) {
      cv::Mat dx, dy, xx, xy, yy;
      cv::Sobel(image, dx, CV_32F, 1, 0, 3, scale, 0, cv::BORDER_REFLECT_101 | cv::BORDER_ISOLATED);
      cv::Sobel(image, dy, CV_32F, 0, 1, 3, scale, 0, cv::BORDER_REFLECT_101 | cv::BORDER_ISOLATED);
      cv::multiply(dx, dx, xx);
      cv::multiply(dx, dy, xy);
      cv::multiply(dy, dy, yy);
      cv::Mat ours_xx, ours_xy, ours_yy;
      products.compute(image, scale, ours_xx, ours_xy, ours_yy);
      const cv::Mat pairs[3][2] = {{ours_xx, xx}, {ours_xy, xy}, {ours_yy, yy}};
      for (const auto& [ours, theirs] : pairs) {
        ASSERT_EQ(ours.size(), image.size());
        ASSERT_EQ(ours.type(), CV_32F);
        double worst = 0;
        cv::minMaxLoc(cv::abs(ours - theirs), nullptr, &worst);
        EXPECT_LT(worst, 1e-6) << image.size();  // products are at most 1/9; float rounding apart
      }
    }
  }
}

TEST(SobelProducts, KeepItsOutputBuffersAndRefusesWhatItCannotFilter) {
  cv::Mat grey(48, 64, CV_8U, cv::Scalar(0));
  grey(cv::Rect(32, 0, 32, 48)).setTo(255);  // one vertical edge: dx only
  SobelProducts products;
  cv::Mat xx, xy, yy;
  products.compute(grey, 1.0f, xx, xy, yy);
  const uchar* kept = xx.data;
  products.compute(grey, 1.0f, xx, xy, yy);
  EXPECT_EQ(xx.data, kept);
  EXPECT_FLOAT_EQ(xx.at<float>(20, 32), 1020.0f * 1020.0f);
  EXPECT_FLOAT_EQ(yy.at<float>(20, 32), 0.0f);
  EXPECT_FLOAT_EQ(xx.at<float>(20, 10), 0.0f);
  cv::Mat colour(8, 8, CV_8UC3), tiny(1, 8, CV_8U);
  EXPECT_THROW(products.compute(colour, 1.0f, xx, xy, yy), std::invalid_argument);
  EXPECT_THROW(products.compute(tiny, 1.0f, xx, xy, yy), std::invalid_argument);
}
