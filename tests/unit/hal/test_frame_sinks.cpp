// The outputs without a device (null, video file, image sequence), the output spec parser, and
// `diminish record` / `diminish replay-to-v4l2` end to end on real data: a recording reads back
// through the replay readers with its timestamps, pixels and calibration.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>
#include <sstream>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "hal/camera/replay/open_replay_source.h"
#include "hal/output/file/file_sinks.h"
#include "hal/output/open_frame_sink.h"
#include "tests/unit/hal/hal_test_support.h"

using namespace diminish;
using namespace diminish::hal;
using diminish::test::sharedData;
using diminish::test::TempDir;
using diminish::test::vispImages;
using ::testing::HasSubstr;

namespace {

namespace fs = std::filesystem;
const fs::path kTool = fs::path(DIMINISH_BIN_DIR) / "diminish";

std::string slurp(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

struct ToolRun {
  int status = -1;
  std::string out, err;
};

ToolRun runTool(const std::string& arguments, const TempDir& tmp) {
  const std::string command = kTool.string() + " " + arguments + " > '" + (tmp / "out.txt").string() + "' 2> '" +
                              (tmp / "err.txt").string() + "'";
  const int raw = std::system(command.c_str());
  return {WIFEXITED(raw) ? WEXITSTATUS(raw) : -1, slurp(tmp / "out.txt"), slurp(tmp / "err.txt")};
}

std::vector<cv::Mat> readAll(CameraSource& source, std::vector<int64_t>* stamps = nullptr) {
  std::vector<cv::Mat> frames;
  ImageFrame frame;
  while (source.read(frame, std::chrono::milliseconds(1000)) == ReadStatus::Frame) {
    frames.push_back(frame.image.clone());
    if (stamps) stamps->push_back(frame.timestamp_ns);
  }
  return frames;
}

}  // namespace

TEST(FrameSinkSpec, RefusesWhatItCannotOpen) {
  const auto null = openFrameSink("null");
  EXPECT_TRUE(null) << null.error();
  for (const std::string spec : {"", "bogus", "file:", "file:out.txt", "kms:a:b:c:d", "kms:card0:X:12x", "v4l2-out:",
                                 "v4l2-out:/dev/video3:H264"}) {
    const auto sink = openFrameSink(spec);
    EXPECT_FALSE(sink) << spec;
    EXPECT_FALSE(sink.error().empty()) << spec;
  }
  const auto missing = openFrameSink("v4l2-out:/dev/diminish-no-such-output");
  EXPECT_FALSE(missing);
  EXPECT_THAT(missing.error(), HasSubstr("/dev/diminish-no-such-output"));
}

TEST(FrameSinkSpec, ParsesWithoutOpening) {
  const auto folder = parseOutputSpec("file:out/");
  ASSERT_TRUE(folder.ok());
  EXPECT_EQ(folder->kind, OutputSpec::Kind::ImageSequence);
  const auto video = parseOutputSpec("file:/no/such/dir/out.mkv");
  ASSERT_TRUE(video.ok()) << "no file is touched: " << video.error();
  EXPECT_EQ(video->kind, OutputSpec::Kind::VideoFile);
  const auto v4l2 = parseOutputSpec("v4l2-out:/dev/video10:BGR24");
  ASSERT_TRUE(v4l2.ok()) << v4l2.error();
  EXPECT_EQ(v4l2->path, "/dev/video10");
  EXPECT_EQ(v4l2->pixel_format, "BGR24");
  const auto kms = parseOutputSpec("kms:card0:Virtual-1:640x480");
  ASSERT_TRUE(kms.ok()) << kms.error();
  EXPECT_EQ(kms->kms.width, 640);
  EXPECT_NE(parseOutputSpec("ftp://x").error().find("unknown output 'ftp://x'"), std::string::npos);
  EXPECT_NE(parseOutputSpec("v4l2-out:/dev/video3:H264").error().find("unknown pixel format"), std::string::npos);
}

// An image folder left writing stops at its byte limit, says so, and stays readable.
TEST(ImageSequenceSink, StopsAtItsSizeLimit) {
  TempDir tmp;
  OutputLimits limits;
  limits.max_file_bytes = 200'000;
  auto opened = openFrameSink("file:" + (tmp / "seq").string() + "/", limits);
  ASSERT_TRUE(opened) << opened.error();
  std::unique_ptr<FrameSink>& sink = *opened;
  EXPECT_EQ(sink->describe(), "file:" + (tmp / "seq").string() + "/");
  cv::Mat noise(240, 320, CV_8UC3);
  cv::randu(noise, 0, 255);  // incompressible: about 230 kB a PNG
  ImageFrame frame;
  frame.image = noise;
  Result<void> written = sink->write(frame);
  EXPECT_TRUE(written) << written.error();
  written = sink->write(frame);
  EXPECT_FALSE(written);
  EXPECT_THAT(written.error(), HasSubstr("reached its size limit"));
  EXPECT_FALSE(sink->write(frame));
  sink.reset();
  EXPECT_TRUE(fs::exists(tmp / "seq" / "000000.png"));
  EXPECT_FALSE(fs::exists(tmp / "seq" / "000001.png"));
  ReplaySourceOptions options;
  options.replay.pacing = Pacing::Fast;
  auto back = openReplaySource((tmp / "seq").string(), options);
  ASSERT_TRUE(back) << back.error();
  EXPECT_EQ(readAll(**back).size(), 1u);
}

TEST(ImageSequenceSink, WritesASequenceTheReplayReadsBackWithItsTimes) {
  const fs::path cube = vispImages("cube");
  DIMINISH_SKIP_WITHOUT(cube);
  TempDir tmp;
  ReplaySourceOptions options;
  options.replay.pacing = Pacing::Fast;
  options.replay.end = 6;
  auto source = openReplaySource(cube.string(), options);
  ASSERT_TRUE(source) << source.error();
  const std::vector<cv::Mat> originals = readAll(**source);
  ASSERT_EQ(originals.size(), 6u);

  auto opened = openFrameSink("file:" + (tmp / "seq").string() + "/");
  ASSERT_TRUE(opened) << opened.error();
  std::unique_ptr<FrameSink>& sink = *opened;
  const std::vector<int64_t> times = {1'000'000'000, 1'033'333'333, 1'066'666'667, 1'066'666'667, 1'200'000'000,
                                      1'233'000'001};
  for (size_t k = 0; k < originals.size(); ++k) {
    ImageFrame f;
    f.image = originals[k];
    f.timestamp_ns = times[k];
    const Result<void> written = sink->write(f);
    ASSERT_TRUE(written) << written.error();
  }
  sink.reset();
  // A second sink on the same folder would overwrite a recording: refused.
  const auto second = openFrameSink("file:" + (tmp / "seq").string() + "/");
  EXPECT_FALSE(second);
  EXPECT_THAT(second.error(), HasSubstr("already holds a recording"));

  auto back = openReplaySource((tmp / "seq").string(), options);
  ASSERT_TRUE(back) << back.error();
  EXPECT_EQ((*back)->info().backend, "tum");
  std::vector<int64_t> stamps;
  const std::vector<cv::Mat> replayed = readAll(**back, &stamps);
  ASSERT_EQ(replayed.size(), originals.size());
  for (size_t k = 0; k < replayed.size(); ++k) {
    ASSERT_EQ(replayed[k].type(), CV_8UC1);  // grey stays grey
    EXPECT_EQ(cv::norm(replayed[k], originals[k], cv::NORM_INF), 0.0) << k;
  }
  // Recorded times come back relative to the first, and a repeated time was nudged forward by 1 ns.
  ASSERT_TRUE((*back)->hasRecordedTimestamps());
  EXPECT_EQ(stamps[1] - stamps[0], times[1] - times[0]);
  EXPECT_EQ(stamps[3] - stamps[2], 1);
  EXPECT_EQ(stamps[5] - stamps[0], times[5] - times[0]);
}

TEST(VideoFileSink, WritesAVideoTheReplayReads) {
  const fs::path cube = vispImages("cube");
  DIMINISH_SKIP_WITHOUT(cube);
  TempDir tmp;
  ReplaySourceOptions options;
  options.replay.pacing = Pacing::Fast;
  options.replay.end = 8;
  auto source = openReplaySource(cube.string(), options);
  ASSERT_TRUE(source) << source.error();
  auto opened = openFrameSink("file:" + (tmp / "out.avi").string());
  ASSERT_TRUE(opened) << opened.error();
  std::unique_ptr<FrameSink>& sink = *opened;
  const std::vector<cv::Mat> originals = readAll(**source);
  for (const cv::Mat& m : originals) {
    ImageFrame f;
    f.image = m;  // grey into a colour video
    const Result<void> written = sink->write(f);
    ASSERT_TRUE(written) << written.error();
  }
  ImageFrame wrong;
  wrong.image = cv::Mat(10, 10, CV_8UC3, cv::Scalar::all(0));
  const Result<void> refused = sink->write(wrong);
  EXPECT_FALSE(refused);
  EXPECT_THAT(refused.error(), HasSubstr("size changed"));
  sink.reset();
  auto back = openReplaySource((tmp / "out.avi").string(), options);
  ASSERT_TRUE(back) << back.error();
  const std::vector<cv::Mat> frames = readAll(**back);
  ASSERT_EQ(frames.size(), originals.size());
  cv::Mat g;
  cv::cvtColor(frames[3], g, cv::COLOR_BGR2GRAY);
  EXPECT_GT(cv::PSNR(g, originals[3]), 30.0);  // MJPG is lossy; a wrong frame would be far below
  EXPECT_LT(cv::PSNR(g, originals[7]), cv::PSNR(g, originals[3]));
}

TEST(RecordCommand, RecordsAReplayWithTimesIdentityAndCalibration) {
  if (!fs::exists(kTool)) GTEST_SKIP() << kTool << " is not built";
  const fs::path cube = vispImages("cube");
  const fs::path intrinsics = sharedData("visp-cube-moving/intrinsics.txt");
  DIMINISH_SKIP_WITHOUT(cube);
  DIMINISH_SKIP_WITHOUT(intrinsics);
  TempDir tmp;
  const fs::path dir = tmp / "rec";
  const ToolRun run = runTool("record '" + cube.string() + "' '" + dir.string() + "' --frames 12 --intrinsics '" +
                                  intrinsics.string() + "'",
                              tmp);
  ASSERT_EQ(run.status, 0) << run.err;
  EXPECT_THAT(run.out, HasSubstr("recorded 12 frames"));
  const auto meta = nlohmann::json::parse(slurp(dir / "recording.json"));
  EXPECT_EQ(meta["format"], "diminish-recording");
  EXPECT_EQ(meta["frames"], 12);
  EXPECT_EQ(meta["backend"], "image-dir");
  EXPECT_EQ(meta["identity"].get<std::string>().find(cube.string()), 0u) << meta["identity"];
  ASSERT_TRUE(meta.contains("intrinsics"));
  EXPECT_EQ(meta["intrinsics"]["width"], 384);

  // Played back (with the recorded calibration), it is the source: same pixels, same calibration.
  ReplaySourceOptions options;
  options.replay.pacing = Pacing::Fast;
  options.intrinsics_file = dir / "intrinsics.txt";
  auto recorded = openReplaySource(dir.string(), options);
  ASSERT_TRUE(recorded) << recorded.error();
  ReplaySourceOptions original_options;
  original_options.replay.pacing = Pacing::Fast;
  original_options.replay.end = 12;
  original_options.intrinsics_file = intrinsics;
  auto original = openReplaySource(cube.string(), original_options);
  ASSERT_TRUE(original) << original.error();
  ASSERT_TRUE((*recorded)->info().intrinsics);
  const CameraIntrinsics& a = *(*recorded)->info().intrinsics;
  const CameraIntrinsics& b = *(*original)->info().intrinsics;
  EXPECT_NEAR(a.fx, b.fx, 1e-6);
  EXPECT_NEAR(a.cy, b.cy, 1e-6);
  EXPECT_NEAR(a.distortion[0], b.distortion[0], 1e-9);
  const auto got = readAll(**recorded), want = readAll(**original);
  ASSERT_EQ(got.size(), 12u);
  ASSERT_EQ(want.size(), 12u);
  for (size_t k = 0; k < got.size(); ++k) EXPECT_EQ(cv::norm(got[k], want[k], cv::NORM_INF), 0.0) << k;

  // `diminish replay` takes the recording as it is.
  const ToolRun replay = runTool("replay '" + dir.string() + "' --fast", tmp);
  EXPECT_EQ(replay.status, 0) << replay.err;
  EXPECT_THAT(replay.out, HasSubstr("tum"));
}

TEST(RecordCommand, RefusesBadInput) {
  if (!fs::exists(kTool)) GTEST_SKIP() << kTool << " is not built";
  TempDir tmp;
  ToolRun run = runTool("record /nonexistent/source '" + (tmp / "rec").string() + "'", tmp);
  EXPECT_EQ(run.status, 1);
  EXPECT_THAT(run.err, HasSubstr("does not exist"));
  run = runTool("record v4l2:serial=3 '" + (tmp / "rec2").string() + "'", tmp);
  EXPECT_EQ(run.status, 1);
  EXPECT_THAT(run.err, HasSubstr("v4l2"));
  // A camera that never appears: no frame within --wait-camera, a clear failure.
  run = runTool("record v4l2:/dev/diminish-no-such-video '" + (tmp / "rec3").string() + "' --wait-camera 0.5", tmp);
  EXPECT_EQ(run.status, 1);
  EXPECT_THAT(run.err, HasSubstr("no-camera"));
  EXPECT_THAT(run.err, HasSubstr("/dev/diminish-no-such-video"));
}

TEST(ReplayToV4l2Command, RefusesWhatIsNotAnOutputDevice) {
  if (!fs::exists(kTool)) GTEST_SKIP() << kTool << " is not built";
  const fs::path cube = vispImages("cube");
  DIMINISH_SKIP_WITHOUT(cube);
  TempDir tmp;
  ToolRun run = runTool("replay-to-v4l2 '" + cube.string() + "' /dev/diminish-no-such-output", tmp);
  EXPECT_EQ(run.status, 1);
  EXPECT_THAT(run.err, HasSubstr("/dev/diminish-no-such-output"));
  run = runTool("replay-to-v4l2 '" + cube.string() + "' /dev/null", tmp);
  EXPECT_EQ(run.status, 1);
  EXPECT_THAT(run.err, HasSubstr("not a V4L2 device"));
  run = runTool("replay-to-v4l2 '" + cube.string() + "' /dev/null --pixel-format H264", tmp);
  EXPECT_EQ(run.status, 1);
  EXPECT_THAT(run.err, HasSubstr("H264"));
}
