// Checks the libcamera backend against vimc inside the HIL guest (tests/hil/guest/libcamera.sh):
//   hil_libcamera_check [CAMERA_ID]     (default: the first camera whose id names vimc)
// Lists the cameras, captures, and checks that the frames hold vimc's test pattern (the sensor's
// default 75% colour bars: eight vertical bars white, yellow, cyan, green, magenta, red, blue,
// black, with text over the upper half), with rising sequence numbers and CLOCK_MONOTONIC timestamps; frames held by the caller
// return their buffers when released; controls the camera lacks are reported. Exit 77 when
// libcamera lists no camera.
#include <time.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "hal/camera/libcamera/open_libcamera_source.h"

using namespace diminish;
using namespace diminish::hal;
using namespace std::chrono_literals;

namespace {

int failures = 0;
void check(bool ok, const std::string& what) {
  std::printf("%s %s\n", ok ? "ok  " : "FAIL", what.c_str());
  std::fflush(stdout);
  if (!ok) ++failures;
}

int64_t monotonicNs() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return int64_t(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

ReadStatus readFrame(CameraSource& source, ImageFrame& frame) {
  ReadStatus status = ReadStatus::Timeout;
  for (int i = 0; i < 20 && status == ReadStatus::Timeout; ++i) status = source.read(frame, 1000ms);
  return status;
}

// Which of B, G, R are "on" in each of the eight bars, sampled in the middle of each bar away
// from its edges (debayering blurs them), as a string like "BGR GR BG G BR R B -"; a "?" marks a
// channel far from both 0 and 75%.
std::string barPattern(const cv::Mat& image, std::string& values) {
  std::string pattern;
  for (int bar = 0; bar < 8; ++bar) {
    const int x0 = image.cols * bar / 8 + image.cols / 32, x1 = image.cols * (bar + 1) / 8 - image.cols / 32;
    // Below the text vimc draws over the upper half (pattern name, sensor size, time).
    const cv::Scalar mean = cv::mean(image(cv::Rect(x0, image.rows * 11 / 20, x1 - x0, image.rows * 2 / 5)));
    std::string on;
    const char* names = "BGR";
    for (int c = 0; c < 3; ++c) {
      if (mean[c] > 96) on += names[c];
      // 75% bars: each channel at 0 or 191 (of 255).
      if (std::abs(mean[c] - (mean[c] > 96 ? 191 : 0)) > 24) on += "?";
    }
    pattern += (pattern.empty() ? "" : " ") + (on.empty() ? std::string("-") : on);
    char text[48];
    std::snprintf(text, sizeof text, "%s(%.0f,%.0f,%.0f)", bar ? " " : "", mean[0], mean[1], mean[2]);
    values += text;
  }
  return pattern;
}

}  // namespace

int main(int argc, char** argv) {
  auto cameras = listLibcameraCameras();
  if (!cameras) {
    std::printf("FAIL %s\n", cameras.error().c_str());
    return 1;
  }
  for (const std::string& id : *cameras) std::printf("  camera: %s\n", id.c_str());
  std::string id = argc > 1 ? argv[1] : "";
  for (const std::string& c : *cameras)
    if (id.empty() && c.find("vimc") != std::string::npos) id = c;
  if (id.empty()) {
    std::printf("SKIP: libcamera lists no vimc camera\n");
    return 77;
  }
  check(true, "libcamera lists " + id);

  LiveCameraOptions options;
  options.width = 640;
  options.height = 480;
  auto opened = openLibcameraSource(id, options);
  check(opened.ok(), "open " + id + (opened.ok() ? "" : ": " + opened.error()));
  if (!opened.ok()) return 1;
  CameraSource& source = **opened;
  check(source.info().backend == "libcamera" && source.info().identity == id, "its identity is the camera id");

  ImageFrame frame;
  std::vector<uint64_t> sequences;
  std::vector<int64_t> stamps;
  for (int i = 0; i < 10; ++i) {
    const ReadStatus status = readFrame(source, frame);
    if (status != ReadStatus::Frame) {
      check(false, std::string("frame ") + std::to_string(i) + ": " + toString(status) + " " + source.lastError());
      return 1;
    }
    sequences.push_back(frame.sequence);
    stamps.push_back(frame.timestamp_ns);
  }
  // The pipeline adjusts the size to what its scaler can do (vimc: 636x480 for 640x480).
  check(frame.image.type() == CV_8UC3 && std::abs(frame.image.cols - 640) <= 16 && std::abs(frame.image.rows - 480) <= 16,
        "frames are BGR near the 640x480 asked for (" + std::to_string(frame.image.cols) + "x" +
            std::to_string(frame.image.rows) + ")");
  bool rising = true;
  for (size_t i = 1; i < sequences.size(); ++i) rising = rising && sequences[i] > sequences[i - 1] && stamps[i] > stamps[i - 1];
  check(rising, "sequence numbers and timestamps rise");
  const double age_ms = double(monotonicNs() - stamps.back()) / 1e6;
  check(age_ms >= 0 && age_ms < 5000, "timestamps are CLOCK_MONOTONIC (last frame " + std::to_string(age_ms) + " ms ago)");

  // The frame is kept in the run folder for a look when a check fails.
  if (const char* out = std::getenv("HIL_OUT")) cv::imwrite(std::string(out) + "/vimc-frame.png", frame.image);
  std::string values;
  const std::string pattern = barPattern(frame.image, values);
  std::printf("  bars: %s\n  means: %s\n", pattern.c_str(), values.c_str());
  check(pattern == "BGR GR BG G BR R B -", "the frame holds vimc's colour bars (" + pattern + ")");
  // Bars are vertical: the column profiles of two bands under the text agree (averaged over rows,
  // which evens out the demosaicing's row-to-row pattern).
  const int h = frame.image.rows;
  cv::Mat top, bottom;
  cv::reduce(frame.image.rowRange(h * 11 / 20, h * 3 / 4), top, 0, cv::REDUCE_AVG, CV_32F);
  cv::reduce(frame.image.rowRange(h * 3 / 4, h), bottom, 0, cv::REDUCE_AVG, CV_32F);
  const double profile_difference = cv::norm(top, bottom, cv::NORM_L1) / double(top.total() * 3);
  check(profile_difference < 6, "the bars are vertical (halves differ by " + std::to_string(profile_difference) + " levels)");

  // Frames held by the caller keep their buffers; releasing them gives the buffers back.
  std::vector<ImageFrame> held(2);
  for (ImageFrame& h : held) readFrame(source, h);
  const cv::Mat copy = held[0].image.clone();
  for (int i = 0; i < 12; ++i) readFrame(source, frame);
  check(cv::norm(copy, held[0].image, cv::NORM_INF) == 0, "a held frame's pixels stay as they were");
  held.clear();
  int delivered = 0;
  for (int i = 0; i < 12; ++i) delivered += readFrame(source, frame) == ReadStatus::Frame;
  check(delivered == 12, "capture goes on after held frames are released (" + std::to_string(delivered) + "/12)");

  // Holding every buffer stalls capture; the stall restarts the camera without requeueing the
  // held buffers (their pixels stay), and releasing them brings frames back.
  frame = {};
  std::vector<ImageFrame> all;
  std::vector<cv::Mat> copies;
  for (int i = 0; i < 16; ++i) {
    ImageFrame f;
    if (source.read(f, 3000ms) != ReadStatus::Frame) break;
    copies.push_back(f.image.clone());
    all.push_back(f);
  }
  ImageFrame extra;
  const ReadStatus stalled = source.read(extra, 500ms);
  const ReadStatus after_restart = source.read(extra, 500ms);
  check(all.size() >= 2 && all.size() < 16 && stalled == ReadStatus::Timeout && after_restart == ReadStatus::Timeout,
        "holding all " + std::to_string(all.size()) + " buffers stalls capture (Timeout, then a restart)");
  bool intact = true;
  for (size_t i = 0; i < all.size(); ++i) intact = intact && cv::norm(copies[i], all[i].image, cv::NORM_INF) == 0;
  check(intact, "the restart leaves the held buffers alone");
  all.clear();
  delivered = 0;
  for (int i = 0; i < 8; ++i) delivered += readFrame(source, extra) == ReadStatus::Frame;
  check(delivered == 8, "released buffers bring frames back after the restart (" + std::to_string(delivered) + "/8)");

  // Controls: vimc has none of exposure, gain, white balance, focus; each is reported.
  const std::vector<std::string> missing = source.lockControls();
  std::string names;
  for (const std::string& m : missing) names += " " + m;
  std::printf("  controls the camera lacks:%s\n", names.c_str());
  bool consistent = true;
  for (CameraControl c : {CameraControl::Exposure, CameraControl::Gain, CameraControl::Focus}) {
    const bool supported = source.control(c).supported;
    const bool listed = std::find(missing.begin(), missing.end(),
                                  c == CameraControl::Exposure ? "exposure" : c == CameraControl::Gain ? "gain" : "focus") != missing.end();
    consistent = consistent && supported != listed;
    if (!supported) consistent = consistent && !source.setControl(c, 1.0) && !source.lastError().empty();
  }
  check(consistent, "lockControls reports exactly the controls the camera lacks, and setting one fails with a reason");
  source.unlockControls();
  check(readFrame(source, frame) == ReadStatus::Frame, "capture goes on after lock and unlock");

  // A camera that is not there.
  auto missing_camera = openLibcameraSource("no-such-camera", options);
  check(!missing_camera.ok() && missing_camera.error().find("no camera 'no-such-camera'") != std::string::npos,
        "an unknown camera id is refused: " + missing_camera.error());

  std::printf("%s\n", failures ? "FAILED" : "all libcamera checks passed");
  return failures ? 1 : 0;
}
