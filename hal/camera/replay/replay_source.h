// A CameraSource that plays a recorded Dataset (image files) or a video file, paced like the
// recording or as fast as it is read, optionally looping over a [start, end) selection.
#pragma once

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>

#include "algo/core/result.h"
#include "hal/camera/camera_source.h"
#include "hal/camera/datasets/dataset.h"

namespace diminish::hal {

enum class Pacing {
  Recorded,   // frame k comes (t_k - t_0) after frame 0: the recorded rate
  Fast,       // each read() returns the next frame at once
  FixedRate,  // ReplayOptions::fps frames per second, whatever the recorded times
};
const char* toString(Pacing pacing);

// The rate at which sequences without recorded times are stamped when no fps is given.
inline constexpr double kDefaultReplayFps = 30.0;

struct ReplayOptions {
  Pacing pacing = Pacing::Recorded;
  // FixedRate: the rate (must be > 0). For sequences without recorded timestamps it is also
  // the rate their timestamps are made at (and Recorded plays them at); 0 means kDefaultReplayFps.
  double fps = 0;
  // After the last selected frame, start again from `start`. Timestamps keep increasing: each
  // pass is shifted by the previous passes' length plus one mean frame interval.
  bool loop = false;
  // The selection, as 0-based source indices (positions in the sequence): `start` is the first
  // frame played (inclusive), `end` is one past the last (exclusive); no `end` plays to the last.
  int64_t start = 0;
  std::optional<int64_t> end;
};

class FrameFeed;

class ReplaySource final : public CameraSource {
 public:
  static Result<std::unique_ptr<ReplaySource>> fromDataset(Dataset dataset, const ReplayOptions& options);
  // `intrinsics` (optional) is the video's calibration; a zero width or height is taken from the file.
  static Result<std::unique_ptr<ReplaySource>> fromVideo(const std::filesystem::path& file,
                                                         const ReplayOptions& options,
                                                         std::optional<CameraIntrinsics> intrinsics = std::nullopt);
  ~ReplaySource() override;

  const SourceInfo& info() const override { return info_; }
  // Frames are 8-bit grey (grey files) or BGR (colour files, videos). frame.image's buffer is
  // reused when the new frame has the same size and type and nothing else shares the buffer.
  ReadStatus read(ImageFrame& frame, std::chrono::milliseconds timeout) override;
  std::optional<WorldToCamera> groundTruthPose(int64_t source_index) const override;
  std::string lastError() const override { return error_; }

  // The dataset being played; null for a video.
  const Dataset* dataset() const { return dataset_ ? &*dataset_ : nullptr; }
  // Calibration of the frame with this source index (datasets with per-view intrinsics have
  // one per view; otherwise info().intrinsics); null when unknown.
  const CameraIntrinsics* intrinsicsOf(int64_t source_index) const;
  // False when timestamps are made from the rate (image folders, Middlebury, COLMAP, NeRF).
  bool hasRecordedTimestamps() const { return recorded_timestamps_; }
  // Frames passed over because they could not be read (ReadStatus::Skipped), over all passes.
  uint64_t framesSkipped() const { return frames_skipped_; }
  const ReplayOptions& options() const { return options_; }

 private:
  using Clock = std::chrono::steady_clock;
  ReplaySource() = default;
  ReadStatus fail(std::string message);
  void schedulePending();

  ReplayOptions options_;
  SourceInfo info_;
  std::optional<Dataset> dataset_;
  std::unique_ptr<FrameFeed> feed_;
  bool recorded_timestamps_ = false;
  double stamp_rate_ = kDefaultReplayFps;  // rate of made-up timestamps, and of loop gaps without two frames
  std::string error_;
  bool failed_ = false;
  bool ended_ = false;

  // The frame chosen but not yet delivered (read() may time out waiting for it).
  bool pending_ = false;
  int64_t pending_index_ = 0;
  int64_t pending_raw_ns_ = 0;  // the feed's timestamp, before the loop offset
  Clock::time_point pending_due_;
  int64_t pending_pacing_ns_ = 0;

  uint64_t sequence_ = 0;
  uint64_t frames_skipped_ = 0;
  bool delivered_any_ = false;
  Clock::time_point last_due_;
  int64_t last_pacing_ns_ = 0;
  // Loop bookkeeping: this pass's first and last raw timestamps and its frame count.
  int64_t loop_offset_ns_ = 0;
  int64_t pass_first_ns_ = 0, pass_last_ns_ = 0;
  int64_t pass_frames_ = 0;
};

}  // namespace diminish::hal
