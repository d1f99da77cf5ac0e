// Outputs without a device: nowhere (null), a video file, or an image sequence that the replay
// readers play back with its timestamps (a TUM-style rgb.txt beside the images).
#pragma once

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>

#include <opencv2/core.hpp>
#include <opencv2/videoio.hpp>

#include "hal/output/frame_sink.h"

namespace diminish::hal {

class NullSink final : public FrameSink {
 public:
  Result<void> write(const ImageFrame&) override {
    ++frames_;
    return {};
  }
  std::string describe() const override { return "null"; }
  uint64_t frames() const { return frames_; }

 private:
  uint64_t frames_ = 0;
};

// A video through OpenCV's videoio (FFmpeg): .avi (MJPG), .mkv (FFV1, lossless), .mp4 (mp4v).
// Opened on the first frame, whose size and colour every later frame must keep.
class VideoFileSink final : public FrameSink {
 public:
  // `max_bytes`: the file stops growing past about this size (checked every 30 frames); 0: no limit.
  VideoFileSink(std::filesystem::path file, double fps, uint64_t max_bytes = 0);
  Result<void> write(const ImageFrame& frame) override;
  std::string describe() const override { return "file:" + file_.string(); }

 private:
  std::filesystem::path file_;
  double fps_;
  uint64_t max_bytes_ = 0, frames_ = 0;
  bool full_ = false;
  cv::VideoWriter writer_;
  cv::Size size_;
  cv::Mat colour_;  // grey frames become BGR here for a colour file
};

// DIR/000000.png, DIR/000001.png, ... and DIR/rgb.txt with one `seconds filename` line per frame
// (the TUM layout: `diminish replay DIR` plays it at its recorded times; `image-dir:DIR` ignores
// them). Grey frames stay grey. Timestamps that do not increase are nudged by 1 ns, since the
// reader requires increasing times.
class ImageSequenceSink final : public FrameSink {
 public:
  // Creates `dir` if needed; refuses one that already holds an rgb.txt (no silent overwrite).
  // `max_bytes`: no image is written once the images written add up to this; 0: no limit.
  static Result<std::unique_ptr<ImageSequenceSink>> open(const std::filesystem::path& dir, std::string extension = "png",
                                                         uint64_t max_bytes = 0);
  ~ImageSequenceSink() override;
  Result<void> write(const ImageFrame& frame) override;
  std::string describe() const override { return "file:" + dir_.string() + "/"; }
  uint64_t frames() const { return count_; }
  uint64_t bytesWritten() const { return bytes_; }

 private:
  ImageSequenceSink() = default;
  std::filesystem::path dir_;  // without a trailing separator
  uint64_t max_bytes_ = 0, bytes_ = 0;
  std::string extension_;
  std::FILE* index_ = nullptr;
  uint64_t count_ = 0;
  int64_t last_ns_ = 0;
};

}  // namespace diminish::hal
