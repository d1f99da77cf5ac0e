#include "hal/output/file/file_sinks.h"

#include <algorithm>
#include <cinttypes>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace diminish::hal {

namespace fs = std::filesystem;

namespace {

std::string limitReached(const std::string& what, uint64_t max_bytes) {
  return what + " reached its size limit of " + std::to_string(max_bytes >> 20) +
         " MiB (daemon.output_max_mib); no further frames are written";
}

}  // namespace

VideoFileSink::VideoFileSink(fs::path file, double fps, uint64_t max_bytes)
    : file_(std::move(file)), fps_(fps > 0 ? fps : 30), max_bytes_(max_bytes) {}

Result<void> VideoFileSink::write(const ImageFrame& frame) {
  if (full_) return Failure{limitReached(file_.string(), max_bytes_)};
  if (max_bytes_ > 0 && ++frames_ % 30 == 0) {
    std::error_code ec;
    if (const uintmax_t size = fs::file_size(file_, ec); !ec && size >= max_bytes_) {
      full_ = true;
      writer_.release();  // close the file properly: what was written stays playable
      return Failure{limitReached(file_.string(), max_bytes_)};
    }
  }
  const cv::Mat& image = frame.image;
  if (image.empty() || image.depth() != CV_8U || (image.channels() != 1 && image.channels() != 3)) {
    return Failure{"frames must be 8-bit grey or BGR"};
  }
  if (!writer_.isOpened()) {
    const std::string ext = file_.extension().string();
    int code = cv::VideoWriter::fourcc('M', 'J', 'P', 'G');
    if (ext == ".mkv") code = cv::VideoWriter::fourcc('F', 'F', 'V', '1');
    if (ext == ".mp4" || ext == ".mov") code = cv::VideoWriter::fourcc('m', 'p', '4', 'v');
    if (!writer_.open(file_.string(), cv::CAP_FFMPEG, code, fps_, image.size(), true)) {
      return Failure{file_.string() + ": cannot be opened for writing as a video"};
    }
    size_ = image.size();
  }
  if (image.size() != size_) {
    return Failure{"frame size changed from " + std::to_string(size_.width) + "x" + std::to_string(size_.height) +
                   " in a video file"};
  }
  if (image.channels() == 1) {
    cv::cvtColor(image, colour_, cv::COLOR_GRAY2BGR);
    writer_.write(colour_);
  } else {
    writer_.write(image);
  }
  return {};
}

Result<std::unique_ptr<ImageSequenceSink>> ImageSequenceSink::open(const fs::path& given, std::string extension,
                                                                   uint64_t max_bytes) {
  const fs::path dir = given.has_filename() ? given : given.parent_path();  // "out/" -> "out"
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) return Failure{dir.string() + ": cannot be created: " + ec.message()};
  if (fs::exists(dir / "rgb.txt", ec))
    return Failure{dir.string() + ": already holds a recording (rgb.txt); choose an empty folder"};
  std::unique_ptr<ImageSequenceSink> sink(new ImageSequenceSink());
  sink->dir_ = dir;
  sink->extension_ = std::move(extension);
  sink->max_bytes_ = max_bytes;
  sink->index_ = std::fopen((dir / "rgb.txt").c_str(), "w");
  if (!sink->index_) return Failure{(dir / "rgb.txt").string() + ": cannot be written"};
  std::fprintf(sink->index_, "# diminish image sequence: seconds (CLOCK_MONOTONIC for live cameras) filename\n");
  return sink;
}

ImageSequenceSink::~ImageSequenceSink() {
  if (index_) std::fclose(index_);
}

Result<void> ImageSequenceSink::write(const ImageFrame& frame) {
  if (frame.image.empty() || frame.image.depth() != CV_8U) return Failure{"frames must be 8-bit grey or BGR"};
  if (max_bytes_ > 0 && bytes_ >= max_bytes_) return Failure{limitReached(dir_.string() + "/", max_bytes_)};
  char name[32];
  std::snprintf(name, sizeof name, "%06" PRIu64 ".%s", count_, extension_.c_str());
  try {
    if (!cv::imwrite((dir_ / name).string(), frame.image)) {
      return Failure{(dir_ / name).string() + ": cannot be written"};
    }
  } catch (const cv::Exception& e) {
    return Failure{(dir_ / name).string() + ": " + e.what()};
  }
  std::error_code ec;
  bytes_ += fs::file_size(dir_ / name, ec);
  int64_t ns = std::max<int64_t>(frame.timestamp_ns, 0);
  if (count_ > 0 && ns <= last_ns_) ns = last_ns_ + 1;
  last_ns_ = ns;
  std::fprintf(index_, "%" PRId64 ".%09" PRId64 " %s\n", ns / 1'000'000'000, ns % 1'000'000'000, name);
  std::fflush(index_);  // a recording cut short stays readable
  ++count_;
  return {};
}

}  // namespace diminish::hal
