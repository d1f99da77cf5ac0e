// ReplaySource: order, selection, looping, pacing, buffer reuse, videos, and the factory that
// tells a source's kind from its path.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <chrono>
#include <cstdlib>
#include <cstring>
#include <fstream>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "hal/camera/datasets/readers.h"
#include "hal/camera/replay/open_replay_source.h"
#include "tests/unit/hal/hal_test_support.h"

using namespace diminish;
using namespace diminish::hal;
using diminish::test::datasetFixture;
using diminish::test::sharedData;
using diminish::test::TempDir;
using diminish::test::vispImages;
using ::testing::HasSubstr;
using Clock = std::chrono::steady_clock;
using std::chrono::milliseconds;

namespace {

constexpr milliseconds kWait{2000};

// Grey images whose every pixel holds `value`, named `name`.
void writeGrey(const std::filesystem::path& file, int value, cv::Size size = {8, 6}) {
  ASSERT_TRUE(cv::imwrite(file.string(), cv::Mat(size, CV_8UC1, cv::Scalar(value))));
}

std::unique_ptr<ReplaySource> open(const std::string& spec, const ReplaySourceOptions& options = {}) {
  auto source = openReplaySource(spec, options);
  EXPECT_TRUE(source.ok()) << source.error();
  return source.ok() ? std::move(source.value()) : nullptr;
}

ReplayOptions fast() {
  ReplayOptions o;
  o.pacing = Pacing::Fast;
  return o;
}

ReplaySourceOptions fastSource() {
  ReplaySourceOptions o;
  o.replay = fast();
  return o;
}

std::vector<int64_t> readIndices(ReplaySource& source, size_t max_frames = 1000) {
  std::vector<int64_t> indices;
  ImageFrame frame;
  while (indices.size() < max_frames && source.read(frame, kWait) == ReadStatus::Frame)
    indices.push_back(frame.source_index);
  return indices;
}

}  // namespace

TEST(Replay, ImageFolderPlaysInNaturalOrderThenEnds) {
  TempDir tmp;
  for (int n : {10, 2, 1, 20}) writeGrey(tmp / ("img" + std::to_string(n) + ".png"), n);
  auto source = open(tmp.path().string(), fastSource());
  ASSERT_TRUE(source);
  EXPECT_EQ(source->info().backend, "image-dir");
  EXPECT_EQ(source->info().frame_count, 4);
  EXPECT_FALSE(source->hasRecordedTimestamps());
  ImageFrame frame;
  std::vector<int> values;
  std::vector<int64_t> stamps;
  for (uint64_t i = 0; i < 4; ++i) {
    ASSERT_EQ(source->read(frame, kWait), ReadStatus::Frame);
    EXPECT_EQ(frame.sequence, i);
    EXPECT_EQ(frame.source_index, int64_t(i));
    EXPECT_EQ(frame.image.type(), CV_8UC1);
    values.push_back(frame.image.at<uchar>(0, 0));
    stamps.push_back(frame.timestamp_ns);
  }
  EXPECT_EQ(values, (std::vector<int>{1, 2, 10, 20}));
  // Without recorded times, frames are stamped at the default 30 fps.
  EXPECT_EQ(stamps[3] - stamps[0], std::llround(3 * 1e9 / kDefaultReplayFps));
  EXPECT_EQ(source->read(frame, kWait), ReadStatus::EndOfStream);
  EXPECT_EQ(source->read(frame, kWait), ReadStatus::EndOfStream);
  EXPECT_EQ(source->lastError(), "");
}

TEST(Replay, StartIsInclusiveEndIsExclusive) {
  ReplaySourceOptions options = fastSource();
  options.replay.start = 1;
  options.replay.end = 4;
  auto source = open(datasetFixture("tum").string(), options);
  ASSERT_TRUE(source);
  EXPECT_EQ(source->info().frame_count, 3);
  EXPECT_EQ(readIndices(*source), (std::vector<int64_t>{1, 2, 3}));

  auto bad = [](int64_t start, std::optional<int64_t> end) {
    ReplaySourceOptions o = fastSource();
    o.replay.start = start;
    o.replay.end = end;
    auto s = openReplaySource(datasetFixture("tum").string(), o);
    EXPECT_FALSE(s.ok());
    return s.ok() ? std::string() : s.error();
  };
  EXPECT_THAT(bad(5, std::nullopt), HasSubstr("past the last frame"));
  EXPECT_THAT(bad(2, 2), HasSubstr("not after start"));
  EXPECT_THAT(bad(0, 6), HasSubstr("past the end"));
  EXPECT_THAT(bad(-1, std::nullopt), HasSubstr("negative"));
}

TEST(Replay, LoopsOverTheSelectionWithIncreasingTimestamps) {
  ReplaySourceOptions options = fastSource();
  options.replay.loop = true;
  options.replay.start = 2;
  options.replay.end = 5;
  auto source = open(datasetFixture("tum").string(), options);
  ASSERT_TRUE(source);
  ImageFrame frame;
  std::vector<int64_t> indices, stamps;
  for (uint64_t i = 0; i < 8; ++i) {
    ASSERT_EQ(source->read(frame, kWait), ReadStatus::Frame);
    EXPECT_EQ(frame.sequence, i);
    indices.push_back(frame.source_index);
    stamps.push_back(frame.timestamp_ns);
  }
  EXPECT_EQ(indices, (std::vector<int64_t>{2, 3, 4, 2, 3, 4, 2, 3}));
  // Recorded 20 ms apart; the next pass starts one interval after the last frame.
  for (size_t i = 1; i < stamps.size(); ++i) EXPECT_EQ(stamps[i] - stamps[i - 1], 20'000'000) << i;
  EXPECT_EQ(stamps[0], 1305031102140000000);
}

TEST(Replay, RecordedPacingTakesTheRecordedTimeFastDoesNot) {
  // The TUM fixture: 5 frames recorded 20 ms apart, 80 ms from first to last.
  for (const Pacing pacing : {Pacing::Recorded, Pacing::Fast}) {
    ReplaySourceOptions options;
    options.replay.pacing = pacing;
    auto source = open(datasetFixture("tum").string(), options);
    ASSERT_TRUE(source);
    EXPECT_TRUE(source->hasRecordedTimestamps());
    EXPECT_NEAR(source->info().nominal_fps, 50.0, 1e-9);
    ImageFrame frame;
    // From before the first read: the schedule starts when that read picks its frame.
    const Clock::time_point first = Clock::now();
    // Fast never waits for a frame's time: each read succeeds with no time to wait at all. (By
    // structure, not by a wall-clock bound, which a loaded machine would break.)
    const std::chrono::milliseconds wait = pacing == Pacing::Fast ? std::chrono::milliseconds(0) : kWait;
    for (int i = 0; i < 5; ++i) {
      ASSERT_EQ(source->read(frame, wait), ReadStatus::Frame) << toString(pacing) << " frame " << i;
      EXPECT_EQ(frame.timestamp_ns, 1305031102100000000 + i * 20'000'000);
    }
    const double elapsed_ms = std::chrono::duration<double, std::milli>(Clock::now() - first).count();
    if (pacing == Pacing::Recorded) {
      EXPECT_GE(elapsed_ms, 79.0);  // a lower bound only: a loaded machine may take longer
    }
    EXPECT_EQ(source->read(frame, kWait), ReadStatus::EndOfStream);
  }
}

TEST(Replay, FixedRatePacing) {
  TempDir tmp;
  for (int i = 0; i < 4; ++i) writeGrey(tmp / ("f" + std::to_string(i) + ".png"), i);
  ReplaySourceOptions options;
  options.replay.pacing = Pacing::FixedRate;
  options.replay.fps = 40;
  auto source = open(tmp.path().string(), options);
  ASSERT_TRUE(source);
  EXPECT_DOUBLE_EQ(source->info().nominal_fps, 40);
  ImageFrame frame;
  const auto first = Clock::now();
  for (int i = 0; i < 4; ++i) ASSERT_EQ(source->read(frame, kWait), ReadStatus::Frame);
  const double elapsed_ms = std::chrono::duration<double, std::milli>(Clock::now() - first).count();
  EXPECT_GE(elapsed_ms, 74.0);  // 3 intervals of 25 ms; no upper bound: a loaded machine may take longer
  // Frames are stamped at that rate too.
  EXPECT_EQ(frame.timestamp_ns, 75'000'000);

  ReplaySourceOptions no_rate;
  no_rate.replay.pacing = Pacing::FixedRate;
  auto refused = openReplaySource(tmp.path().string(), no_rate);
  ASSERT_FALSE(refused.ok());
  EXPECT_THAT(refused.error(), HasSubstr("fps"));
}

TEST(Replay, TimeoutLeavesTheFrameForTheNextRead) {
  ReplaySourceOptions options;
  options.replay.pacing = Pacing::FixedRate;
  options.replay.fps = 5;
  auto source = open(datasetFixture("tum").string(), options);
  ASSERT_TRUE(source);
  ImageFrame frame;
  ASSERT_EQ(source->read(frame, kWait), ReadStatus::Frame);
  // The next frame is due 200 ms later: short waits time out, and the frame is not skipped.
  EXPECT_EQ(source->read(frame, milliseconds(1)), ReadStatus::Timeout);
  EXPECT_EQ(source->read(frame, milliseconds(0)), ReadStatus::Timeout);
  ASSERT_EQ(source->read(frame, kWait), ReadStatus::Frame);
  EXPECT_EQ(frame.source_index, 1);
  EXPECT_EQ(frame.sequence, 1u);
}

TEST(Replay, ReusesTheCallersBufferUnlessSomeoneHoldsIt) {
  const auto dir = vispImages("cube");
  DIMINISH_SKIP_WITHOUT(dir);
  auto source = open(dir.string(), fastSource());
  ASSERT_TRUE(source);
  ImageFrame frame;
  ASSERT_EQ(source->read(frame, kWait), ReadStatus::Frame);
  const uchar* buffer = frame.image.data;
  for (int i = 0; i < 5; ++i) {
    ASSERT_EQ(source->read(frame, kWait), ReadStatus::Frame);
    EXPECT_EQ(frame.image.data, buffer) << "frame " << frame.source_index;
  }
  // A caller that keeps the previous image keeps its pixels.
  const cv::Mat kept = frame.image;
  const cv::Mat kept_copy = kept.clone();
  ASSERT_EQ(source->read(frame, kWait), ReadStatus::Frame);
  EXPECT_NE(frame.image.data, kept.data);
  EXPECT_EQ(cv::norm(kept, kept_copy, cv::NORM_INF), 0);
  EXPECT_GT(cv::norm(frame.image, kept, cv::NORM_L1), 0);  // the camera moves: a different image
}

TEST(Replay, GreyStaysGreyColourIsBgr) {
  auto grey = open(datasetFixture("visp/images").string(), fastSource());
  ASSERT_TRUE(grey);
  ImageFrame frame;
  ASSERT_EQ(grey->read(frame, kWait), ReadStatus::Frame);
  EXPECT_EQ(frame.image.type(), CV_8UC1);
  EXPECT_EQ(frame.image.size(), cv::Size(16, 12));

  auto colour = open(datasetFixture("tum").string(), fastSource());
  ASSERT_TRUE(colour);
  for (int i = 0; i < 5; ++i) {
    ASSERT_EQ(colour->read(frame, kWait), ReadStatus::Frame);
    ASSERT_EQ(frame.image.type(), CV_8UC3);
    // The fixture's frame i was written as BGR (20 + 40 i, 100, 220 - 30 i).
    const cv::Vec3b bgr = frame.image.at<cv::Vec3b>(10, 14);
    EXPECT_EQ(bgr, cv::Vec3b(20 + 40 * i, 100, 220 - 30 * i)) << "frame " << i;
  }
}

TEST(Replay, GroundTruthAndIntrinsicsComeFromTheDataset) {
  auto tum = open(datasetFixture("tum").string(), fastSource());
  ASSERT_TRUE(tum);
  EXPECT_TRUE(tum->groundTruthPose(0));
  EXPECT_FALSE(tum->groundTruthPose(2));  // no ground truth within 20 ms
  EXPECT_FALSE(tum->groundTruthPose(-1));
  EXPECT_FALSE(tum->groundTruthPose(5));
  EXPECT_NEAR(tum->groundTruthPose(4)->cameraCentre().x(), 1.3, 1e-12);
  EXPECT_FALSE(tum->info().intrinsics);

  const auto dir = sharedData("templeRing");
  DIMINISH_SKIP_WITHOUT(dir);
  auto temple = open(dir.string(), fastSource());
  ASSERT_TRUE(temple);
  EXPECT_EQ(temple->info().backend, "middlebury");
  ASSERT_TRUE(temple->info().intrinsics);
  EXPECT_DOUBLE_EQ(temple->info().intrinsics->fx, 1520.4);
  ImageFrame frame;
  ASSERT_EQ(temple->read(frame, kWait), ReadStatus::Frame);
  EXPECT_EQ(frame.image.type(), CV_8UC3);
  EXPECT_EQ(frame.image.size(), cv::Size(640, 480));
  ASSERT_TRUE(temple->groundTruthPose(frame.source_index));
  EXPECT_EQ(temple->groundTruthPose(frame.source_index)->matrix(), temple->dataset()->views[0].ground_truth->matrix());
}

TEST(Replay, PerViewIntrinsicsAreCheckedAgainstEachFrame) {
  auto source = open(datasetFixture("colmap_models").string(), fastSource());
  ASSERT_TRUE(source);
  EXPECT_FALSE(source->info().intrinsics);  // six cameras
  ASSERT_NE(source->intrinsicsOf(3), nullptr);
  EXPECT_DOUBLE_EQ(source->intrinsicsOf(3)->distortion[1], 0.0625);  // frame10 is the RADIAL camera
  EXPECT_EQ(readIndices(*source).size(), 6u);
}

TEST(Replay, FramesThatDoNotFitTheirCalibrationStopTheReplay) {
  Dataset d;
  d.format = "image-dir";
  d.views.push_back({datasetFixture("visp/images/image.0000.pgm"), "image.0000.pgm", {}, {}, {}});
  d.intrinsics = CameraIntrinsics::pinhole(640, 480, 500, 500, 320, 240);
  auto source = ReplaySource::fromDataset(d, fast());
  ASSERT_TRUE(source.ok()) << source.error();
  ImageFrame frame;
  EXPECT_EQ((*source)->read(frame, kWait), ReadStatus::Error);
  EXPECT_THAT((*source)->lastError(), HasSubstr("is 16x12 but its calibration is for 640x480"));
  EXPECT_EQ((*source)->read(frame, kWait), ReadStatus::Error);
}

// One corrupt file in a recording is passed over and counted; the frames after it still play.
TEST(Replay, AnUndecodableFileIsSkippedNotTheEnd) {
  TempDir tmp;
  writeGrey(tmp / "a1.png", 1);
  diminish::test::writeText(tmp / "a2.png", "this is not a PNG");
  writeGrey(tmp / "a3.png", 3);
  auto source = open(tmp.path().string(), fastSource());
  ASSERT_TRUE(source);
  ImageFrame frame;
  EXPECT_EQ(source->read(frame, kWait), ReadStatus::Frame);
  EXPECT_EQ(frame.source_index, 0);
  EXPECT_EQ(source->read(frame, kWait), ReadStatus::Skipped);
  EXPECT_THAT(source->lastError(), HasSubstr("a2.png"));
  EXPECT_THAT(source->lastError(), HasSubstr("frame 1 skipped"));
  EXPECT_EQ(source->read(frame, kWait), ReadStatus::Frame);
  EXPECT_EQ(frame.source_index, 2);
  EXPECT_EQ(source->read(frame, kWait), ReadStatus::EndOfStream);
  EXPECT_EQ(source->framesSkipped(), 1u);
}

// A recorded file that only looks like a DICOM image (the signature at byte 128, a stream cut
// short) used to reach OpenCV's gdcm decoder, which abort()s the process: now it is one more
// unreadable frame, refused by its first bytes before any decoder sees it (found by fuzzing).
TEST(Replay, AFileNoReplayFormatClaimsNeverReachesADecoder) {
  TempDir tmp;
  writeGrey(tmp / "a1.png", 1);
  std::string dicom(128, '\xb0');
  dicom[0] = '\xff';
  dicom[1] = '\xd8';
  dicom[2] = '\x05';
  dicom += "DICM\xb0";
  diminish::test::writeText(tmp / "a2.png", dicom);
  auto source = open(tmp.path().string(), fastSource());
  ASSERT_TRUE(source);
  ImageFrame frame;
  EXPECT_EQ(source->read(frame, kWait), ReadStatus::Frame);
  EXPECT_EQ(source->read(frame, kWait), ReadStatus::Skipped);
  EXPECT_THAT(source->lastError(), HasSubstr("not a PNG, JPEG, PNM, BMP or TIFF image"));
  EXPECT_FALSE(diminish::hal::probeImageSize(tmp / "a2.png"));
  EXPECT_TRUE(diminish::hal::probeImageSize(tmp / "a1.png"));
}

// OpenCV's PNM decoder claims "P1".."P6" only when a space follows, and passes anything else on
// to the decoders after it (gdcm among them), so the replay's check asks for the same.
TEST(Replay, ThePnmSignatureIsTheOneOpenCvsDecoderClaims) {
  using diminish::hal::hasReplayImageSignature;
  auto claims = [](std::string bytes) {
    bytes.resize(132, '\xf7');
    std::memcpy(bytes.data() + 128, "DICM", 4);
    return hasReplayImageSignature(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size());
  };
  EXPECT_TRUE(claims("P5\n640 480\n255\n"));
  EXPECT_TRUE(claims("P6 2 2 255 "));
  EXPECT_FALSE(claims("P5\xf7"));
  EXPECT_FALSE(claims("P7\n"));
  EXPECT_FALSE(claims("P"));
}

// A looping replay whose every frame is unreadable ends instead of spinning over them forever.
TEST(Replay, ALoopOfOnlyUnreadableFramesEnds) {
  TempDir tmp;
  diminish::test::writeText(tmp / "a1.png", "not a PNG");
  diminish::test::writeText(tmp / "a2.png", "not a PNG either");
  ReplaySourceOptions options = fastSource();
  options.replay.loop = true;
  auto source = open(tmp.path().string(), options);
  ASSERT_TRUE(source);
  ImageFrame frame;
  EXPECT_EQ(source->read(frame, kWait), ReadStatus::Skipped);
  EXPECT_EQ(source->read(frame, kWait), ReadStatus::Skipped);
  EXPECT_EQ(source->read(frame, kWait), ReadStatus::EndOfStream);
}

TEST(Replay, VideoFileRoundTrip) {
  TempDir tmp;
  const auto file = tmp / "clip.avi";
  const cv::Size size(64, 48);
  std::vector<cv::Mat> written;
  {
    cv::VideoWriter writer(file.string(), cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 25.0, size, true);
    ASSERT_TRUE(writer.isOpened());
    for (int i = 0; i < 12; ++i) {
      cv::Mat f(size, CV_8UC3, cv::Scalar(10 + 20 * i, 128, 250 - 20 * i));
      cv::circle(f, {8 + 4 * i, 24}, 6, cv::Scalar(255, 255, 255), cv::FILLED);
      writer.write(f);
      written.push_back(f);
    }
  }
  auto source = open(file.string(), fastSource());
  ASSERT_TRUE(source);
  EXPECT_EQ(source->info().backend, "video");
  EXPECT_NEAR(source->info().nominal_fps, 25.0, 1e-6);
  EXPECT_EQ(source->info().frame_count, 12);
  EXPECT_EQ(source->dataset(), nullptr);
  ImageFrame frame;
  int count = 0;
  int64_t previous = 0;
  while (source->read(frame, kWait) == ReadStatus::Frame) {
    ASSERT_LT(count, 12);
    EXPECT_EQ(frame.source_index, count);
    ASSERT_EQ(frame.image.size(), size);
    ASSERT_EQ(frame.image.type(), CV_8UC3);
    // MJPEG is lossy: close, not equal.
    EXPECT_LT(cv::norm(frame.image, written[count], cv::NORM_L1) / (size.area() * 3), 6.0) << "frame " << count;
    if (count > 0) {
      EXPECT_NEAR(double(frame.timestamp_ns - previous), 40e6, 1e6) << "frame " << count;
    }
    previous = frame.timestamp_ns;
    ++count;
  }
  EXPECT_EQ(count, 12);
  EXPECT_EQ(source->lastError(), "");

  // A selection, looped.
  ReplaySourceOptions options = fastSource();
  options.replay.start = 3;
  options.replay.end = 6;
  options.replay.loop = true;
  auto selection = open(file.string(), options);
  ASSERT_TRUE(selection);
  EXPECT_EQ(selection->info().frame_count, 3);
  EXPECT_EQ(readIndices(*selection, 7), (std::vector<int64_t>{3, 4, 5, 3, 4, 5, 3}));

  // Intrinsics for a video take its size; a size that differs is refused.
  ReplaySourceOptions calibrated = fastSource();
  calibrated.intrinsics = CameraIntrinsics::pinhole(0, 0, 50, 50, 32, 24);
  auto with_intrinsics = open(file.string(), calibrated);
  ASSERT_TRUE(with_intrinsics);
  EXPECT_EQ(with_intrinsics->info().intrinsics->width, 64);
  calibrated.intrinsics = CameraIntrinsics::pinhole(640, 480, 50, 50, 32, 24);
  auto refused = openReplaySource(file.string(), calibrated);
  ASSERT_FALSE(refused.ok());
  EXPECT_THAT(refused.error(), HasSubstr("64x48"));
}

TEST(Replay, NotAVideo) {
  TempDir tmp;
  diminish::test::writeText(tmp / "clip.mp4", "not a video at all");
  auto source = openReplaySource((tmp / "clip.mp4").string(), {});
  ASSERT_FALSE(source.ok());
  EXPECT_THAT(source.error(), HasSubstr("cannot be opened as a video"));
}

// ---- the factory -----------------------------------------------------------------------------

TEST(OpenReplaySource, DetectsTheKindFromThePath) {
  auto kind = [](const std::string& spec, const ReplaySourceOptions& options = {}) {
    auto location = locateReplaySource(spec, options);
    return location.ok() ? location->kind : "error: " + location.error();
  };
  EXPECT_EQ(kind(datasetFixture("tum").string()), "tum");
  EXPECT_EQ(kind(datasetFixture("tum/rgb.txt").string()), "tum");
  EXPECT_EQ(kind(datasetFixture("nerf_blender").string()), "nerf");
  EXPECT_EQ(kind(datasetFixture("nerf_ngp/transforms.json").string()), "nerf");
  EXPECT_EQ(kind(datasetFixture("colmap_models").string()), "colmap");
  EXPECT_EQ(kind(datasetFixture("colmap_models/images.txt").string()), "colmap");
  EXPECT_EQ(kind(datasetFixture("visp/images").string()), "image-dir");
  ReplaySourceOptions visp;
  visp.visp_xml = datasetFixture("visp/camera.xml");
  EXPECT_EQ(kind(datasetFixture("visp/images").string(), visp), "visp");
  EXPECT_EQ(kind("image-dir:" + datasetFixture("tum/rgb").string()), "image-dir");
  EXPECT_THAT(kind("/no/such/place"), HasSubstr("does not exist"));
  EXPECT_THAT(kind(datasetFixture("tum/rgb/1305031102.100000.png").string()), HasSubstr("a single image"));
  ReplaySourceOptions misspelt;
  misspelt.kind = "vidoe";
  EXPECT_THAT(kind(datasetFixture("tum").string(), misspelt), HasSubstr("unknown source kind"));
  ReplaySourceOptions tum_kind;
  tum_kind.kind = "tum";
  EXPECT_THAT(kind("nerf:" + datasetFixture("tum").string(), tum_kind), HasSubstr("but the kind"));
  TempDir empty;
  EXPECT_THAT(kind(empty.path().string()), HasSubstr("cannot tell what it holds"));

  const auto shared = sharedData("");
  DIMINISH_SKIP_WITHOUT(shared);
  EXPECT_EQ(kind(sharedData("templeRing").string()), "middlebury");
  EXPECT_EQ(kind(sharedData("dino/dino_par.txt").string()), "middlebury");
  EXPECT_EQ(kind(sharedData("visp-cube-moving/images").string()), "image-dir");
  auto kitti = locateReplaySource(sharedData("kitti07").string(), {});
  ASSERT_TRUE(kitti.ok()) << kitti.error();
  EXPECT_EQ(kitti->kind, "colmap");
  EXPECT_EQ(kitti->path, sharedData("kitti07") / "colmap");
  EXPECT_EQ(kind(sharedData("visp-cube-moving").string()), "colmap");
  EXPECT_EQ(kind("colmap:" + sharedData("visp-cube-moving").string()), "colmap");
}

TEST(OpenReplaySource, IntrinsicsFileForAnImageFolder) {
  const auto images = sharedData("visp-cube-moving/images");
  DIMINISH_SKIP_WITHOUT(images);
  ReplaySourceOptions options = fastSource();
  options.intrinsics_file = sharedData("visp-cube-moving/intrinsics.txt");
  auto source = open(images.string(), options);
  ASSERT_TRUE(source);
  ASSERT_TRUE(source->info().intrinsics);
  EXPECT_EQ(source->info().intrinsics->width, 384);  // the file has no size: the images give it
  EXPECT_EQ(source->info().intrinsics->height, 288);
  EXPECT_DOUBLE_EQ(source->info().intrinsics->distortion[0], -0.097679614601164172);
  EXPECT_EQ(source->info().frame_count, 80);

  // Kinds that carry a calibration refuse a second one; two at once are refused too.
  auto colmap = openReplaySource(sharedData("visp-cube-moving").string(), options);
  ASSERT_FALSE(colmap.ok());
  EXPECT_THAT(colmap.error(), HasSubstr("carry their own calibration"));
  options.intrinsics = CameraIntrinsics::pinhole(384, 288, 500, 500, 192, 144);
  auto both = openReplaySource(images.string(), options);
  ASSERT_FALSE(both.ok());
  EXPECT_THAT(both.error(), HasSubstr("not both"));
}

TEST(OpenReplaySource, VispSequenceAndTumCalibration) {
  const auto dir = vispImages("mbt/cube");
  DIMINISH_SKIP_WITHOUT(dir);
  ReplaySourceOptions options = fastSource();
  options.visp_xml = vispImages("mbt/cube.xml");
  options.replay.end = 3;
  auto source = open(dir.string(), options);
  ASSERT_TRUE(source);
  EXPECT_EQ(source->info().backend, "visp");
  EXPECT_DOUBLE_EQ(source->info().intrinsics->fx, 547.7367575);
  ImageFrame frame;
  ASSERT_EQ(source->read(frame, kWait), ReadStatus::Frame);
  EXPECT_EQ(frame.image.type(), CV_8UC1);
  EXPECT_EQ(frame.image.size(), cv::Size(640, 480));

  ReplaySourceOptions tum = fastSource();
  auto fr3 = tumFreiburgIntrinsics("fr3");
  ASSERT_TRUE(fr3.ok());
  tum.intrinsics = *fr3;
  // fr3 is for 640x480 images; the fixture's are 16x12, so the first frame is refused.
  auto mismatched = open(datasetFixture("tum").string(), tum);
  ASSERT_TRUE(mismatched);
  EXPECT_EQ(mismatched->read(frame, kWait), ReadStatus::Error);
  EXPECT_THAT(mismatched->lastError(), HasSubstr("640x480"));
}
