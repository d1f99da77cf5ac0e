// BoxFilter (algo/core/box_filter.h) against cv::boxFilter, and that it keeps its buffers.
#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "algo/core/box_filter.h"

using namespace diminish;

TEST(BoxFilter, ComputesWhatOpenCvsBoxFilterComputes) {
  cv::RNG rng(3);
  BoxFilter filter;
  for (const cv::Size size : {cv::Size(640, 480), cv::Size(37, 11), cv::Size(5, 5), cv::Size(3, 40)}) {
    cv::Mat src(size, CV_32F);
    rng.fill(src, cv::RNG::UNIFORM, 0, 65025);  // squared grey levels, as the stale-model check has
    for (int radius : {0, 1, 4, 12}) {
      for (bool normalize : {true, false}) {
        cv::Mat ours, theirs;
        filter.apply(src, ours, radius, normalize);
        cv::boxFilter(src, theirs, CV_32F, cv::Size(2 * radius + 1, 2 * radius + 1), cv::Point(-1, -1), normalize,
                      cv::BORDER_REFLECT_101);
        ASSERT_EQ(ours.size(), src.size());
        ASSERT_EQ(ours.type(), CV_32F);
        double worst = 0;
        cv::minMaxLoc(cv::abs(ours - theirs) / (cv::abs(theirs) + 1), nullptr, &worst);
        EXPECT_LT(worst, 1e-5) << size << " radius " << radius << (normalize ? " mean" : " sum");
      }
    }
  }
}

TEST(BoxFilter, WritesIntoAViewOfAKeptBuffer) {
  cv::Mat src(100, 120, CV_32F);
  cv::RNG(5).fill(src, cv::RNG::UNIFORM, 0, 255);
  cv::Mat buffer(480, 640, CV_32F, cv::Scalar(-1));
  const uchar* data = buffer.data;
  cv::Mat view = buffer(cv::Rect(0, 0, 120, 100));
  BoxFilter filter;
  filter.apply(src, view, 4, true);
  EXPECT_EQ(view.data, data);                        // written in place, not reallocated
  EXPECT_EQ(buffer.at<float>(100, 0), -1.0f);        // nothing outside the view
  cv::Mat theirs;
  cv::boxFilter(src, theirs, CV_32F, cv::Size(9, 9));
  EXPECT_LT(cv::norm(view, theirs, cv::NORM_INF), 1e-3);
}

TEST(BoxFilter, RefusesWhatItCannotFilter) {
  BoxFilter filter;
  cv::Mat out;
  EXPECT_THROW(filter.apply(cv::Mat(10, 10, CV_8U), out, 1, true), std::invalid_argument);
  EXPECT_THROW(filter.apply(cv::Mat(10, 10, CV_32F), out, -1, true), std::invalid_argument);
}
