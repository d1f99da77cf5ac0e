// Checks the V4L2 backend against real drivers inside the HIL guest (tests/hil/guest/v4l2.sh):
//   hil_v4l2_check psnr RECORDED_DIR SOURCE_DIR MIN_DB MIN_FRAMES
//       every recorded frame matches a source frame (in order) with PSNR >= MIN_DB, and clearly
//       better than the other source frames
//   hil_v4l2_check formats SPEC            each format the device offers: negotiated and converted
//                                          (vivid's 75% colour bars), or refused with a clear error
//   hil_v4l2_check select SPEC             size and frame-rate selection
//   hil_v4l2_check unplug SPEC DRIVER_DIR DEVICE   unbind mid-stream -> NoCamera; bind -> frames again
//   hil_v4l2_check controls SPEC           lock / unlock of exposure, gain, white balance, focus
// Prints one line per check; exits 1 when any failed.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>
#include <tuple>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "hal/camera/camera_source.h"
#include "hal/camera/datasets/readers.h"
#include "hal/camera/device_buffer.h"
#include "hal/camera/v4l2/v4l2_source.h"
#include "hal/common/pixel_conversion.h"

using namespace diminish;
using namespace diminish::hal;
namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

namespace {

int failures = 0;

void check(bool ok, const std::string& what) {
  std::printf("%s %s\n", ok ? "ok  " : "FAIL", what.c_str());
  std::fflush(stdout);
  if (!ok) ++failures;
}

double psnr(const cv::Mat& a, const cv::Mat& b) {
  if (a.size() != b.size()) return 0;
  const double mse = cv::norm(a, b, cv::NORM_L2SQR) / double(a.total());
  return mse <= 1e-10 ? 99.0 : 10.0 * std::log10(255.0 * 255.0 / mse);
}

cv::Mat grey(const cv::Mat& m) {
  if (m.channels() == 1) return m;
  cv::Mat g;
  cv::cvtColor(m, g, cv::COLOR_BGR2GRAY);
  return g;
}

// Reads until a frame arrives or `seconds` pass; the last status.
ReadStatus readFrame(CameraSource& source, ImageFrame& frame, double seconds) {
  const auto until = Clock::now() + std::chrono::duration<double>(seconds);
  ReadStatus s = ReadStatus::Timeout;
  while (Clock::now() < until) {
    s = source.read(frame, std::chrono::milliseconds(200));
    if (s == ReadStatus::Frame || s == ReadStatus::Error || s == ReadStatus::EndOfStream) return s;
  }
  return s;
}

// vivid's default test pattern: eight vertical 75% bars, white yellow cyan green magenta red blue
// black, left to right. Samples the middle of each bar near the bottom (below any on-screen text);
// the largest channel error. `samples` (optional) receives what was read, for the log.
int colourBarError(const cv::Mat& image, bool grey_format, std::string* samples = nullptr) {
  static const int kBgr[8][3] = {{191, 191, 191}, {0, 191, 191}, {191, 191, 0}, {0, 191, 0},
                                 {191, 0, 191},   {0, 0, 191},   {191, 0, 0},   {0, 0, 0}};
  const cv::Mat g = grey(image);
  const int y = image.rows * 7 / 8;  // below the on-screen text (the script also turns it off)
  int worst = 0;
  if (samples) samples->clear();
  for (int bar = 0; bar < 8; ++bar) {
    const int x = int((bar + 0.5) * image.cols / 8);
    if (samples) {
      char t[48];
      if (image.channels() == 1)
        std::snprintf(t, sizeof t, " %d", image.at<uint8_t>(y, x));
      else
        std::snprintf(t, sizeof t, " (%d,%d,%d)", image.at<cv::Vec3b>(y, x)[0], image.at<cv::Vec3b>(y, x)[1],
                      image.at<cv::Vec3b>(y, x)[2]);
      *samples += t;
    }
    const int* want = kBgr[bar];
    if (grey_format || image.channels() == 1) {
      const double luma = 0.114 * want[0] + 0.587 * want[1] + 0.299 * want[2];
      worst = std::max(worst, int(std::abs(g.at<uint8_t>(y, x) - luma)));
    } else {
      const cv::Vec3b got = image.at<cv::Vec3b>(y, x);
      for (int c = 0; c < 3; ++c) worst = std::max(worst, std::abs(int(got[c]) - want[c]));
    }
  }
  return worst;
}

std::vector<fs::path> imagesIn(const fs::path& dir) {
  auto files = listImageFiles(dir);
  return files ? *files : std::vector<fs::path>{};
}

int cmdPsnr(const fs::path& recorded, const fs::path& source_dir, double min_db, int min_frames) {
  std::vector<cv::Mat> sources;
  for (const auto& p : imagesIn(source_dir)) sources.push_back(grey(cv::imread(p.string(), cv::IMREAD_UNCHANGED)));
  const auto frames = imagesIn(recorded);
  check(!sources.empty(), "source frames read from " + source_dir.string() + ": " + std::to_string(sources.size()));
  check(int(frames.size()) >= min_frames,
        "recorded frames: " + std::to_string(frames.size()) + " (at least " + std::to_string(min_frames) + ")");
  int previous = -1, in_order = 0, matched = 0;
  double worst_best = 99, worst_margin = 99;
  for (const auto& f : frames) {
    const cv::Mat got = grey(cv::imread(f.string(), cv::IMREAD_UNCHANGED));
    double best = -1, second = -1;
    int best_index = -1;
    for (size_t k = 0; k < sources.size(); ++k) {
      const double p = psnr(got, sources[k]);
      if (p > best) {
        second = best;
        best = p;
        best_index = int(k);
      } else if (p > second) {
        second = p;
      }
    }
    worst_best = std::min(worst_best, best);
    worst_margin = std::min(worst_margin, best - second);
    matched += best >= min_db;
    in_order += best_index >= previous;
    previous = best_index;
  }
  char text[200];
  std::snprintf(text, sizeof text, "every recorded frame matches a source frame: worst PSNR %.1f dB (need %.1f), %d/%zu",
                worst_best, min_db, matched, frames.size());
  check(!frames.empty() && matched == int(frames.size()), text);
  std::snprintf(text, sizeof text, "the match is unambiguous: worst margin over the next-best source frame %.1f dB",
                worst_margin);
  check(!frames.empty() && worst_margin >= 3.0, text);
  check(in_order == int(frames.size()), "frames arrive in source order (" + std::to_string(in_order) + "/" +
                                            std::to_string(frames.size()) + ")");
  return failures ? 1 : 0;
}

int cmdFormats(const std::string& spec) {
  auto devices = listV4l2Devices();
  const V4l2DeviceInfo* device = nullptr;
  auto selector = parseV4l2Selector(spec);
  for (const auto& d : devices)
    if ((selector->kind == V4l2Selector::Kind::Path && d.path == selector->value) ||
        (selector->kind == V4l2Selector::Kind::Card && d.card == selector->value))
      device = &d;
  check(device != nullptr, "device " + spec + " is listed");
  if (!device) return 1;
  int converted = 0;
  for (const std::string& entry : device->formats) {
    const std::string code = entry.substr(0, entry.find(' '));
    const auto format = pixelFormatFromName(code);
    LiveCameraOptions o;
    o.width = 320;
    o.height = 240;
    o.pixel_format = code;
    if (!format) {
      // Not one the backend converts: asking for it must fail clearly, at once.
      auto refused = openV4l2Source(spec, o);
      check(!refused && !refused.error().empty(), code + ": not converted, refused: " + refused.error());
      continue;
    }
    auto source = openV4l2Source(spec, o);
    check(bool(source), code + ": opens" + (source ? "" : ": " + source.error()));
    if (!source) continue;
    ImageFrame frame;
    ReadStatus s = ReadStatus::Timeout;
    for (int k = 0; k < 3; ++k) s = readFrame(**source, frame, 10);  // the third: the pattern has settled
    check(s == ReadStatus::Frame, code + ": frames arrive (" + std::string(toString(s)) + " " + (*source)->lastError() + ")");
    if (s != ReadStatus::Frame) continue;
    const bool is_grey = *format == PixelFormat::GREY;
    std::string samples;
    const int error = colourBarError(frame.image, is_grey, &samples);
    std::printf("     %s bars:%s\n", code.c_str(), samples.c_str());
    const auto* buffer = static_cast<const DeviceBuffer*>(frame.buffer_owner.get());
    char text[300];
    std::snprintf(text, sizeof text, "%s: %s, %dx%d %s, colour bars within %d levels (need <= 40), dmabuf %s", code.c_str(),
                  (*source)->info().stream.c_str(), frame.image.cols, frame.image.rows,
                  frame.image.channels() == 1 ? "grey" : "BGR", error, buffer && buffer->dmabuf_fd >= 0 ? "exported" : "none");
    check(error <= 40 && frame.image.channels() == (is_grey ? 1 : 3) && buffer && buffer->fourcc == fourccOf(*format),
          text);
    converted += error <= 40;
  }
  check(converted >= 5, "converted formats: " + std::to_string(converted) + " (YUYV UYVY NV12 GREY RGB24 BGR24 offered by vivid)");
  return failures ? 1 : 0;
}

int cmdSelect(const std::string& spec) {
  for (auto [w, h, fps] : {std::tuple{640, 480, 15.0}, std::tuple{1280, 720, 30.0}, std::tuple{330, 250, 30.0}}) {
    LiveCameraOptions o;
    o.width = w;
    o.height = h;
    o.fps = fps;
    o.pixel_format = "YUYV";
    auto source = openV4l2Source(spec, o);
    check(bool(source), "opens for " + std::to_string(w) + "x" + std::to_string(h));
    if (!source) continue;
    ImageFrame frame;
    const ReadStatus s = readFrame(**source, frame, 10);
    const auto& info = (*source)->info();
    char text[300];
    std::snprintf(text, sizeof text, "asked %dx%d @%g: got %dx%d, stream '%s'", w, h, fps, frame.image.cols,
                  frame.image.rows, info.stream.c_str());
    // vivid's webcam offers 320x180 640x360 640x480 1280x720 1920x1080 ...: exact where offered.
    const bool exact_offered = !(w == 330);
    check(s == ReadStatus::Frame && (!exact_offered || (frame.image.cols == w && frame.image.rows == h)) &&
              (exact_offered || frame.image.cols == 320),
          text);
    if (w == 640) check(std::abs(info.nominal_fps - fps) < 0.5, "frame rate selected: " + std::to_string(info.nominal_fps));
  }
  return failures ? 1 : 0;
}

void writeSysfs(const std::string& file, const std::string& value) {
  std::ofstream f(file);
  f << value;
  f.flush();
  check(bool(f), "write '" + value + "' to " + file);
}

int cmdUnplug(const std::string& spec, const std::string& driver_dir, const std::string& device) {
  V4l2Recovery recovery;
  recovery.reopen_interval_ms = 300;
  recovery.stall_restart_ms = 1500;
  LiveCameraOptions o;
  o.width = 320;
  o.height = 180;
  auto source = openV4l2Source(spec, o, recovery);
  check(bool(source), "opens " + spec + (source ? "" : ": " + source.error()));
  if (!source) return 1;
  ImageFrame frame, held;
  check(readFrame(**source, frame, 10) == ReadStatus::Frame, "frames before the unplug");
  check(readFrame(**source, held, 10) == ReadStatus::Frame, "a second frame, held across the unplug");
  const uint64_t seq_before = held.sequence;
  writeSysfs(driver_dir + "/unbind", device);
  ReadStatus s = ReadStatus::Frame;
  const auto t0 = Clock::now();
  while (Clock::now() - t0 < std::chrono::seconds(10) && s != ReadStatus::NoCamera) s = (*source)->read(frame, std::chrono::milliseconds(200));
  check(s == ReadStatus::NoCamera, "unbinding mid-stream gives no-camera (" + std::string(toString(s)) + ": " +
                                       (*source)->lastError() + ")");
  s = (*source)->read(frame, std::chrono::milliseconds(500));
  check(s == ReadStatus::NoCamera, "still no-camera while unbound (" + std::string(toString(s)) + ")");
  held = ImageFrame{};  // releasing a frame of the vanished device is safe
  writeSysfs(driver_dir + "/bind", device);
  s = readFrame(**source, frame, 20);
  check(s == ReadStatus::Frame, "binding again brings frames back without reopening by hand (" + std::string(toString(s)) +
                                    ": " + (*source)->lastError() + ")");
  if (s == ReadStatus::Frame) {
    readFrame(**source, frame, 5);
    std::string samples;
    check(colourBarError(frame.image, false, &samples) <= 40, "the frames after the reopen hold the test pattern:" + samples);
    check(frame.sequence > seq_before, "sequence numbers keep counting across the reopen");
  }
  return failures ? 1 : 0;
}

int cmdControls(const std::string& spec) {
  auto source = openV4l2Source(spec, LiveCameraOptions{});
  check(bool(source), "opens " + spec);
  if (!source) return 1;
  CameraSource& s = **source;
  const CameraControl all[] = {CameraControl::Exposure, CameraControl::Gain, CameraControl::WhiteBalance,
                               CameraControl::Focus};
  std::vector<ControlState> before;
  for (CameraControl c : all) {
    const ControlState st = s.control(c);
    before.push_back(st);
    std::printf("     %s: supported %d auto %d value %g\n", toString(c), st.supported, st.automatic, st.value);
  }
  const auto missing = s.lockControls();
  int supported = 0;
  for (size_t k = 0; k < 4; ++k) {
    const bool listed = std::find(missing.begin(), missing.end(), toString(all[k])) != missing.end();
    check(listed == !before[k].supported, std::string(toString(all[k])) + (listed ? " reported missing" : " locked"));
    if (before[k].supported) {
      ++supported;
      check(!s.control(all[k]).automatic, std::string(toString(all[k])) + " is manual while locked");
    }
  }
  s.unlockControls();
  for (size_t k = 0; k < 4; ++k)
    if (before[k].supported)
      check(s.control(all[k]).automatic == before[k].automatic, std::string(toString(all[k])) + ": auto mode restored");
  // A value outside the device's range is refused with a reason.
  for (size_t k = 0; k < 4; ++k)
    if (before[k].supported && s.control(all[k]).supported) {
      const bool set = s.setControl(all[k], 1e12);
      check(!set && !s.lastError().empty(), std::string(toString(all[k])) + ": out-of-range value refused: " + s.lastError());
      break;
    }
  std::printf("     %d of 4 controls supported by %s\n", supported, spec.c_str());
  return failures ? 1 : 0;
}

}  // namespace

int main(int argc, char** argv) {
  const std::vector<std::string> a(argv + 1, argv + argc);
  if (a.size() == 5 && a[0] == "psnr") return cmdPsnr(a[1], a[2], std::stod(a[3]), std::stoi(a[4]));
  if (a.size() == 2 && a[0] == "formats") return cmdFormats(a[1]);
  if (a.size() == 2 && a[0] == "select") return cmdSelect(a[1]);
  if (a.size() == 4 && a[0] == "unplug") return cmdUnplug(a[1], a[2], a[3]);
  if (a.size() == 2 && a[0] == "controls") return cmdControls(a[1]);
  std::fprintf(stderr, "usage: hil_v4l2_check psnr|formats|select|unplug|controls ... (see the source)\n");
  return 2;
}
