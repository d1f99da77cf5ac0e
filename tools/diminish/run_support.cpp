#include "tools/diminish/run_support.h"

#include <chrono>
#include <filesystem>
#include <sstream>
#include <stdexcept>

#include <opencv2/imgproc.hpp>

#include "tools/diminish/commands.h"

namespace diminish::tool {

std::unique_ptr<hal::GpuContext> makeGpuContext() { return diminish::makeGpuContext(settings().gpu); }

CapturedModel captureFromSource(hal::CameraSource& source, const CameraIntrinsics& intrinsics,
                                const CaptureOptions& options) {
  CaptureSession session(intrinsics, options);
  CapturedModel out;
  ImageFrame frame;
  while (true) {
    const hal::ReadStatus status = source.read(frame, std::chrono::milliseconds(5000));
    if (status == hal::ReadStatus::EndOfStream) break;
    if (status != hal::ReadStatus::Frame) throw std::runtime_error("reading the capture frames: " + source.lastError());
    session.feed(frame);
    ++out.frames;
  }
  if (const std::string why = session.noModelReason(); !why.empty())
    throw std::runtime_error("no model from " + std::to_string(out.frames) + " capture frames: " + why);
  const CaptureSummary summary = session.finish();
  out.model = session.model();
  out.model.metadata.scale_convention = "median-depth";
  out.model.metadata.calibration = intrinsics;
  out.trajectory = session.trajectory();
  out.message = summary.message;
  return out;
}

void sideBySide(const std::vector<const cv::Mat*>& panels, const std::vector<std::string>& labels, cv::Mat& out) {
  if (panels.empty()) return;
  const int height = panels.front()->rows;
  int width = 0;
  for (const cv::Mat* p : panels) width += int(std::lround(p->cols * double(height) / p->rows));
  out.create(height, width, CV_8UC3);
  int x = 0;
  cv::Mat scaled, colour;
  for (size_t i = 0; i < panels.size(); ++i) {
    const cv::Mat& p = *panels[i];
    const int w = int(std::lround(p.cols * double(height) / p.rows));
    if (p.channels() == 1)
      cv::cvtColor(p, colour, cv::COLOR_GRAY2BGR);
    else
      colour = p;
    cv::resize(colour, scaled, cv::Size(w, height), 0, 0, cv::INTER_AREA);
    scaled.copyTo(out(cv::Rect(x, 0, w, height)));
    if (i < labels.size()) {
      const double scale = std::max(0.4, height / 600.0);
      cv::putText(out, labels[i], {x + 6, int(18 * scale / 0.5)}, cv::FONT_HERSHEY_SIMPLEX, scale, {0, 0, 0}, 3, cv::LINE_AA);
      cv::putText(out, labels[i], {x + 6, int(18 * scale / 0.5)}, cv::FONT_HERSHEY_SIMPLEX, scale, {255, 255, 255}, 1,
                  cv::LINE_AA);
    }
    x += w;
  }
}

std::vector<double> parseNumbers(const std::string& text, size_t count, const std::string& what) {
  std::vector<double> values;
  std::stringstream in(text);
  std::string item;
  while (std::getline(in, item, ',')) {
    size_t used = 0;
    double v = 0;
    try {
      v = std::stod(item, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used == 0 || used != item.size() || !std::isfinite(v))
      throw std::invalid_argument(what + ": '" + item + "' is not a number");
    values.push_back(v);
  }
  if (values.size() != count)
    throw std::invalid_argument(what + ": expected " + std::to_string(count) + " comma-separated numbers, got '" + text + "'");
  return values;
}

}  // namespace diminish::tool
