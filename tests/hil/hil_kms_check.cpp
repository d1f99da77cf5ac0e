// Checks the KMS output against vkms inside the HIL guest (tests/hil/guest/kms.sh):
//   hil_kms_check [SPEC]        (default kms:card0:Virtual-1:640x480)
// Sets the mode, shows frames paced by flip events, and reads what was scanned out back through
// vkms's writeback connector to compare it with what was drawn: same-size colour frames pixel for
// pixel, a smaller frame scaled and letterboxed, a grey frame. Also: a second output on the same
// card is refused with the DRM-master message. Exit 77 when there is no /dev/dri/card0.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "hal/output/kms/open_kms_sink.h"
#include "tests/hil/kms_writeback.h"

using namespace diminish;
using namespace diminish::hal;
using Clock = std::chrono::steady_clock;

namespace {

int failures = 0;
void check(bool ok, const std::string& what) {
  std::printf("%s %s\n", ok ? "ok  " : "FAIL", what.c_str());
  std::fflush(stdout);
  if (!ok) ++failures;
}

// Colour blocks, gradients and a frame number band: every channel and position matters.
cv::Mat testFrame(int width, int height, int index) {
  cv::Mat image(height, width, CV_8UC3);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x)
      image.at<cv::Vec3b>(y, x) = cv::Vec3b(uchar(x * 255 / width), uchar(y * 255 / height), uchar((x / 16 + y / 16) % 2 ? 220 : 30));
  cv::rectangle(image, {width / 8, height / 8, width / 4, height / 4}, cv::Scalar(0, 0, 255), cv::FILLED);
  cv::rectangle(image, {width / 2, height / 2, width / 3, height / 5}, cv::Scalar(255, 255, 0), cv::FILLED);
  cv::rectangle(image, {(index * 7) % (width - 20), 0, 20, 12}, cv::Scalar(255, 255, 255), cv::FILLED);
  return image;
}

double psnr(const cv::Mat& a, const cv::Mat& b) {
  const double mse = cv::norm(a, b, cv::NORM_L2SQR) / double(a.total() * a.channels());
  return mse <= 1e-10 ? 99.0 : 10.0 * std::log10(255.0 * 255.0 / mse);
}

std::optional<cv::Mat> show(FrameSink& sink, const cv::Mat& image, int repeats) {
  ImageFrame frame;
  frame.image = image;
  for (int i = 0; i < repeats; ++i)
    if (Result<void> written = sink.write(frame); !written) {
      std::printf("  write: %s\n", written.error().c_str());
      return std::nullopt;
    }
  Result<cv::Mat> back = test::readBackKmsScanout(sink);
  if (!back) {
    std::printf("  read-back: %s\n", back.error().c_str());
    return std::nullopt;
  }
  return *back;
}

}  // namespace

int main(int argc, char** argv) {
  const std::string spec = argc > 1 ? argv[1] : "kms:card0:Virtual-1:640x480";
  if (!std::filesystem::exists("/dev/dri/card0")) {
    std::printf("SKIP: no /dev/dri/card0 (vkms not loaded)\n");
    return 77;
  }
  Result<KmsSinkOptions> parsed = parseKmsSpec(spec);
  if (!parsed) {
    std::printf("FAIL %s\n", parsed.error().c_str());
    return 1;
  }
  const KmsSinkOptions options = *parsed;
  Result<std::unique_ptr<FrameSink>> opened = openKmsSink(options);
  check(opened.ok(), "open " + spec + (opened ? ": " + (*opened)->describe() : ": " + opened.error()));
  if (!opened) return 1;
  std::unique_ptr<FrameSink> sink = std::move(*opened);
  const int W = options.width, H = options.height;

  // A second output on the card: the first holds DRM master.
  {
    Result<std::unique_ptr<FrameSink>> second = openKmsSink(options);
    check(!second && second.error().find("DRM master") != std::string::npos, "a second output is refused: " + second.error());
  }

  // Paced flips: 12 frames take at least ~10 vblanks (vkms runs at 60 Hz). Few, as software
  // rendering under QEMU's TCG is slow.
  const auto t0 = Clock::now();
  ImageFrame frame;
  Result<void> written;
  for (int i = 0; i < 12 && written; ++i) {
    frame.image = testFrame(W, H, i);
    written = sink->write(frame);
  }
  const double seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  check(written.ok(), "12 frames written" + (written ? "" : ": " + written.error()));
  check(seconds >= 10.0 / 60 * 0.9, "flips are paced by the display: 12 frames in " + std::to_string(seconds) + " s");

  // Same size: what was scanned out is what was drawn.
  const cv::Mat drawn = testFrame(W, H, 99);
  if (auto back = show(*sink, drawn, 2)) {
    cv::Mat diff;
    cv::absdiff(*back, drawn, diff);
    double max_diff = 0;
    cv::minMaxLoc(diff.reshape(1), nullptr, &max_diff);
    check(back->size() == drawn.size() && max_diff <= 2,
          "writeback equals the drawn frame (max difference " + std::to_string(max_diff) + ")");
  } else {
    check(false, "writeback of a same-size frame");
  }

  // Smaller, other aspect: scaled to fit, centred, black around.
  const cv::Mat small = testFrame(W / 2, H / 3, 5);
  if (auto back = show(*sink, small, 2)) {
    const double scale = std::min(double(W) / small.cols, double(H) / small.rows);
    const int w = int(small.cols * scale + 0.5), h = int(small.rows * scale + 0.5);
    const cv::Rect inside((W - w) / 2, (H - h) / 2, w, h);
    cv::Mat expected;
    cv::resize(small, expected, inside.size(), 0, 0, cv::INTER_LINEAR);
    const double p = psnr((*back)(inside), expected);
    cv::Mat outside = back->clone();
    outside(inside).setTo(cv::Scalar::all(0));
    check(p > 28, "a smaller frame is scaled into the middle (PSNR " + std::to_string(p) + " dB)");
    check(cv::countNonZero(outside.reshape(1)) == 0, "and letterboxed in black");
  } else {
    check(false, "writeback of a scaled frame");
  }

  // Grey.
  cv::Mat grey;
  cv::cvtColor(testFrame(W, H, 7), grey, cv::COLOR_BGR2GRAY);
  if (auto back = show(*sink, grey, 2)) {
    cv::Mat expected;
    cv::cvtColor(grey, expected, cv::COLOR_GRAY2BGR);
    check(psnr(*back, expected) > 45, "a grey frame is shown as grey (PSNR " + std::to_string(psnr(*back, expected)) + " dB)");
  } else {
    check(false, "writeback of a grey frame");
  }

  // Flips continue after read-backs.
  frame.image = drawn;
  Result<void> flipped = sink->write(frame);
  if (flipped) flipped = sink->write(frame);
  check(flipped.ok(), "flipping goes on after a read-back " + flipped.error());

  // Errors: a connector or mode the card lacks.
  KmsSinkOptions wrong = options;
  wrong.connector = "HDMI-A-9";
  sink.reset();
  Result<std::unique_ptr<FrameSink>> refused = openKmsSink(wrong);
  check(!refused && refused.error().find("no connector HDMI-A-9") != std::string::npos, "unknown connector: " + refused.error());
  wrong = options;
  wrong.width = 123;
  wrong.height = 45;
  refused = openKmsSink(wrong);
  check(!refused && refused.error().find("offers no 123x45 mode") != std::string::npos, "unknown mode: " + refused.error());

  std::printf("%s\n", failures ? "FAILED" : "all kms checks passed");
  return failures ? 1 : 0;
}
