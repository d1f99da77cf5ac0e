// SquareMorphology (algo/core/square_morphology.h) against cv::dilate / cv::erode with a square
// kernel and their default border, to the bit, and that it writes into a kept buffer's view.
#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "algo/core/square_morphology.h"

using namespace diminish;

TEST(SquareMorphology, ComputesWhatOpenCvsDilateAndErodeCompute) {
  cv::RNG rng(9);
  SquareMorphology morphology;
  for (const cv::Size size : {cv::Size(640, 480), cv::Size(37, 11), cv::Size(5, 5), cv::Size(1, 9), cv::Size(3, 40)}) {
    cv::Mat values(size, CV_8U), mask(size, CV_8U);
    rng.fill(values, cv::RNG::UNIFORM, 0, 256);
    rng.fill(mask, cv::RNG::UNIFORM, 0, 2);
    mask *= 255;
    mask(cv::Rect(0, 0, size.width, size.height / 2)) = 0;  // a sparse half, as masks are
    cv::Mat big(size.height + 6, size.width + 8, CV_8U, cv::Scalar(7));
    cv::Mat view = big(cv::Rect(3, 2, size.width, size.height));  // not continuous
    values.copyTo(view);
    for (const cv::Mat* src : {&values, &mask, &view}) {
      for (int radius : {0, 1, 2, 3, 8, 40}) {
        const cv::Mat kernel = cv::getStructuringElement(cv::MORPH_RECT, cv::Size(2 * radius + 1, 2 * radius + 1));
        cv::Mat ours, theirs;
        morphology.dilate(*src, ours, radius);
        cv::dilate(src->clone(), theirs, kernel);  // a clone: OpenCV would read a view's parent
        ASSERT_EQ(ours.size(), src->size());
        EXPECT_EQ(cv::norm(ours, theirs, cv::NORM_INF), 0) << "dilate " << size << " radius " << radius;
        morphology.erode(*src, ours, radius);
        cv::erode(src->clone(), theirs, kernel);
        EXPECT_EQ(cv::norm(ours, theirs, cv::NORM_INF), 0) << "erode " << size << " radius " << radius;
      }
    }
  }
}

TEST(SquareMorphology, WritesIntoAViewOfAKeptBuffer) {
  cv::Mat src(100, 120, CV_8U, cv::Scalar(0));
  src(cv::Rect(50, 40, 3, 3)) = 255;
  cv::Mat buffer(480, 640, CV_8U, cv::Scalar(9));
  const uchar* data = buffer.data;
  cv::Mat view = buffer(cv::Rect(0, 0, 120, 100));
  SquareMorphology morphology;
  morphology.dilate(src, view, 5);
  EXPECT_EQ(view.data, data);                   // written in place, not reallocated
  EXPECT_EQ(buffer.at<uint8_t>(100, 0), 9);     // nothing outside the view
  EXPECT_EQ(cv::countNonZero(view), 13 * 13);   // the 3x3 square grown by 5 each way
  EXPECT_THROW(morphology.dilate(cv::Mat(4, 4, CV_32F), view, 1), std::invalid_argument);
  EXPECT_THROW(morphology.erode(src, view, -1), std::invalid_argument);
}
