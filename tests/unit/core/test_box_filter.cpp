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

// meanReplicate against cv::blur(BORDER_REPLICATE), exactly: whole images (radius past their size
// included) and views of a larger image, at its edges and inside it, where cv::blur reads the
// pixels around the view from that image (the compositor's alpha is such a view).
TEST(BoxFilter, MeanReplicateComputesWhatCvBlurComputes) {
  cv::RNG rng(11);
  BoxFilter filter;
  for (const cv::Size size : {cv::Size(640, 480), cv::Size(37, 11), cv::Size(5, 5), cv::Size(3, 40), cv::Size(1, 1)}) {
    cv::Mat src(size, CV_8UC1);
    rng.fill(src, cv::RNG::UNIFORM, 0, 256);
    for (int radius : {0, 1, 4, 7, 8, 12, 20}) {
      cv::Mat ours, theirs;
      filter.meanReplicate(src, ours, radius);
      cv::blur(src, theirs, cv::Size(2 * radius + 1, 2 * radius + 1), cv::Point(-1, -1), cv::BORDER_REPLICATE);
      ASSERT_EQ(ours.size(), src.size());
      EXPECT_EQ(cv::norm(ours, theirs, cv::NORM_INF), 0) << size << " radius " << radius;
    }
  }
  // A mask-like image (0 and 255 in blocks) and views of it.
  cv::Mat whole(120, 160, CV_8UC1, cv::Scalar(0));
  for (int k = 0; k < 12; ++k) {
    const int x = rng.uniform(0, 150), y = rng.uniform(0, 110);
    whole(cv::Rect(x, y, rng.uniform(1, 160 - x), rng.uniform(1, 120 - y))).setTo(255);
  }
  for (const cv::Rect view : {cv::Rect(0, 0, 160, 120), cv::Rect(0, 0, 40, 30), cv::Rect(30, 20, 50, 60),
                              cv::Rect(120, 90, 40, 30), cv::Rect(10, 100, 150, 20), cv::Rect(79, 0, 1, 120)}) {
    for (int radius : {1, 8, 17}) {
      cv::Mat ours(whole.size(), CV_8UC1, cv::Scalar(7)), theirs(whole.size(), CV_8UC1, cv::Scalar(7));
      cv::Mat ours_view = ours(view);
      const uchar* data = ours_view.data;
      filter.meanReplicate(whole(view), ours_view, radius);
      cv::Mat theirs_view = theirs(view);
      cv::blur(whole(view), theirs_view, cv::Size(2 * radius + 1, 2 * radius + 1), cv::Point(-1, -1),
               cv::BORDER_REPLICATE);
      EXPECT_EQ(ours_view.data, data) << "reallocated instead of written into the view";
      EXPECT_EQ(cv::norm(ours, theirs, cv::NORM_INF), 0) << view << " radius " << radius;  // and nothing outside it
    }
  }
}
