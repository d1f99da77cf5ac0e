// daemon/preview_feed.h: a view is offered only while watched and at most max_fps times a
// second (by the offer times given, not the clock), the encoder turns it into a JPEG of the
// image, a viewer gets only the latest, and the ROI outline is drawn at the frame's pose.
#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "daemon/preview_feed.h"

using namespace diminish;
using namespace diminish::daemon;
using namespace std::chrono_literals;

namespace {
constexpr int64_t kSecond = 1'000'000'000;

cv::Mat decode(const Jpeg& jpeg) {
  return jpeg ? cv::imdecode(*jpeg, cv::IMREAD_COLOR) : cv::Mat();
}

// offer() skips a frame when the encoder holds the lock at that moment (the frame path never
// waits); the tests that need a given frame offered offer it until it is taken.
void offerSurely(PreviewFeed& feed, PreviewView view, int64_t t, const cv::Mat& image,
                 const std::optional<PreviewFeed::Pose>& at = std::nullopt) {
  const uint64_t before = feed.offered(view);
  while (feed.offered(view) == before) feed.offer(view, t, image, cv::Mat(), at);
}
}  // namespace

TEST(PreviewFeed, NothingIsOfferedWhileNobodyWatches) {
  PreviewFeed feed(15);
  EXPECT_FALSE(feed.wants(PreviewView::Output, kSecond));
  {
    PreviewFeed::Watch watch(feed, PreviewView::Output);
    EXPECT_TRUE(feed.wants(PreviewView::Output, kSecond));
    EXPECT_FALSE(feed.wants(PreviewView::Input, kSecond)) << "only the watched view";
  }
  EXPECT_FALSE(feed.wants(PreviewView::Output, kSecond));
}

TEST(PreviewFeed, TheRateIsCappedByTheOfferTimes) {
  PreviewFeed feed(10);  // 100 ms apart at least
  PreviewFeed::Watch watch(feed, PreviewView::Output);
  const cv::Mat frame(48, 64, CV_8UC3, cv::Scalar(10, 20, 30));
  int offered = 0;
  for (int64_t t = kSecond; t < 2 * kSecond; t += kSecond / 30) {  // one second of a 30 fps camera
    if (feed.wants(PreviewView::Output, t)) {
      feed.offer(PreviewView::Output, t, frame);
      ++offered;
    }
  }
  EXPECT_GE(offered, 9);
  EXPECT_LE(offered, 10);
}

TEST(PreviewFeed, AViewerGetsAJpegOfTheOfferedImage) {
  PreviewFeed feed(15);
  PreviewFeed::Watch watch(feed, PreviewView::Input);
  uint64_t seen = feed.sequence(PreviewView::Input);
  cv::Mat frame(120, 160, CV_8UC3, cv::Scalar(0, 0, 0));
  cv::rectangle(frame, {40, 30, 80, 60}, cv::Scalar(255, 255, 255), cv::FILLED);
  offerSurely(feed, PreviewView::Input, kSecond, frame);
  const cv::Mat got = decode(feed.waitNewer(PreviewView::Input, seen, 30s));
  ASSERT_FALSE(got.empty());
  EXPECT_EQ(got.size(), frame.size());
  EXPECT_GT(got.at<cv::Vec3b>(60, 80)[0], 200);
  EXPECT_LT(got.at<cv::Vec3b>(5, 5)[0], 40);
  EXPECT_EQ(feed.encoded(PreviewView::Input), 1u);
  // Nothing newer: the viewer waits, and gets null at its timeout.
  EXPECT_EQ(feed.waitNewer(PreviewView::Input, seen, 50ms), nullptr);
}

TEST(PreviewFeed, ASlowViewerSkipsToTheLatestFrame) {
  PreviewFeed feed(1000);
  PreviewFeed::Watch watch(feed, PreviewView::Output);
  uint64_t seen = feed.sequence(PreviewView::Output);
  // Offers while the viewer reads nothing: none of them waits for it (some may be skipped).
  for (int i = 1; i < 20; ++i) {
    const cv::Mat frame(32, 32, CV_8UC3, cv::Scalar::all(i * 10));
    feed.offer(PreviewView::Output, kSecond + i * kSecond, frame);
  }
  offerSurely(feed, PreviewView::Output, 30 * kSecond, cv::Mat(32, 32, CV_8UC3, cv::Scalar::all(200)));
  // The viewer's next frames end with the last one offered; at most one older comes first.
  cv::Mat got;
  int frames_seen = 0;
  for (int tries = 0; tries < 300; ++tries) {
    got = decode(feed.waitNewer(PreviewView::Output, seen, 100ms));
    if (!got.empty()) ++frames_seen;
    if (!got.empty() && got.at<cv::Vec3b>(16, 16)[0] > 190) break;
  }
  // A queue would hand the viewer all 20 in turn; the feed keeps only the latest of each view.
  EXPECT_LT(frames_seen, 20) << "a slow viewer skips to the latest; it is not handed every frame";
  ASSERT_FALSE(got.empty());
  EXPECT_NEAR(got.at<cv::Vec3b>(16, 16)[0], 200, 6);
  EXPECT_LE(feed.encoded(PreviewView::Output), feed.offered(PreviewView::Output));
}

TEST(PreviewFeed, TheRoiOutlineIsDrawnAtTheFramesPose) {
  PreviewFeed feed(15);
  PreviewFeed::Watch watch(feed, PreviewView::Output);
  // A camera at the origin looking down +z; an upright cylinder 2 units ahead.
  Roi roi;
  roi.base_centre = Eigen::Vector3d(0, 0.2, 2);
  roi.axis = Eigen::Vector3d(0, -1, 0);
  roi.radius = 0.2;
  roi.height = 0.4;
  feed.setRois({roi});
  PreviewFeed::Pose at{WorldToCamera{}, CameraIntrinsics::pinhole(160, 120, 100, 100, 80, 60)};
  uint64_t seen = feed.sequence(PreviewView::Output);
  const cv::Mat frame(120, 160, CV_8UC3, cv::Scalar(0, 0, 0));
  offerSurely(feed, PreviewView::Output, kSecond, frame, at);
  const cv::Mat got = decode(feed.waitNewer(PreviewView::Output, seen, 30s));
  ASSERT_FALSE(got.empty());
  // The outline is yellow (B low, G and R high) around the cylinder's silhouette (x 70..90).
  cv::Mat yellow;
  cv::inRange(got, cv::Scalar(0, 150, 150), cv::Scalar(120, 255, 255), yellow);
  EXPECT_GT(cv::countNonZero(yellow), 40);
  EXPECT_EQ(cv::countNonZero(yellow(cv::Rect(0, 0, 50, 120))), 0) << "nothing far from the cylinder";
  // Without a pose: no outline.
  offerSurely(feed, PreviewView::Output, 2 * kSecond, frame);
  const cv::Mat plain = decode(feed.waitNewer(PreviewView::Output, seen, 30s));
  ASSERT_FALSE(plain.empty());
  cv::inRange(plain, cv::Scalar(0, 150, 150), cv::Scalar(120, 255, 255), yellow);
  EXPECT_EQ(cv::countNonZero(yellow), 0);
}

TEST(PreviewFeed, StoppingReleasesWaitingViewers) {
  PreviewFeed feed(15);
  uint64_t seen = 0;
  std::thread viewer([&] { EXPECT_EQ(feed.waitNewer(PreviewView::Output, seen, 600s), nullptr); });
  std::this_thread::sleep_for(20ms);
  feed.stop();
  viewer.join();
  EXPECT_FALSE(feed.wants(PreviewView::Output, kSecond));
}
