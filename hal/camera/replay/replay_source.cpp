#include "hal/camera/replay/replay_source.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <thread>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "hal/camera/datasets/readers.h"

namespace diminish::hal {

namespace fs = std::filesystem;

// Where frames come from: steps through the selection and decodes the current frame.
class FrameFeed {
 public:
  virtual ~FrameFeed() = default;
  // Steps to the next selected frame. False at the end of the selection, or on failure (then
  // `error` says why).
  virtual bool next(std::string& error) = 0;
  virtual int64_t index() const = 0;        // source index of the current frame
  virtual int64_t timestampNs() const = 0;  // its recorded time (or one made from the rate)
  virtual bool decode(cv::Mat& out, std::string& error) = 0;
  // Back to before the first selected frame.
  virtual bool rewind(std::string& error) = 0;
};

namespace {

// Only the backends that read files, FFmpeg first (GStreamer prints warnings for every file it
// refuses). Not CAP_ANY: it also tries the camera backends, and gphoto2's autodetection scans the
// USB bus (and leaks what libusb lists: found by LeakSanitizer) for a file it cannot read anyway.
bool openCapture(cv::VideoCapture& capture, const fs::path& file) {
  for (const int backend : {cv::CAP_FFMPEG, cv::CAP_OPENCV_MJPEG, cv::CAP_GSTREAMER})
    if (capture.open(file.string(), backend) && capture.isOpened()) return true;
  return false;
}

int64_t nsFromRate(int64_t index, double fps) { return std::llround(static_cast<double>(index) * 1e9 / fps); }

// Reads a whole file into `buffer`, reusing its capacity (no allocation once it is big enough).
bool readWholeFile(const fs::path& path, std::vector<uchar>& buffer, std::string& error) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) {
    error = path.string() + ": " + std::strerror(errno);
    return false;
  }
  struct stat st {};
  bool ok = ::fstat(fd, &st) == 0;
  if (ok) {
    buffer.resize(static_cast<size_t>(st.st_size));
    size_t done = 0;
    while (ok && done < buffer.size()) {
      const ssize_t n = ::read(fd, buffer.data() + done, buffer.size() - done);
      if (n < 0 && errno == EINTR) continue;
      ok = n > 0;
      if (ok) done += static_cast<size_t>(n);
    }
  }
  if (!ok) error = path.string() + ": read error: " + std::strerror(errno);
  ::close(fd);
  return ok;
}

class DatasetFeed final : public FrameFeed {
 public:
  DatasetFeed(const Dataset& dataset, int64_t begin, int64_t end, double stamp_rate)
      : dataset_(dataset),
        begin_(begin),
        end_(end),
        stamp_rate_(stamp_rate),
        recorded_(dataset.hasTimestamps()),
        position_(begin - 1) {}

  bool next(std::string&) override { return ++position_ < end_; }
  int64_t index() const override { return position_; }
  int64_t timestampNs() const override {
    return recorded_ ? *dataset_.views[position_].timestamp_ns : nsFromRate(position_, stamp_rate_);
  }
  bool decode(cv::Mat& out, std::string& error) override {
    const fs::path& path = dataset_.views[position_].image_path;
    if (!readWholeFile(path, file_bytes_, error)) return false;
    if (!hasReplayImageSignature(file_bytes_.data(), file_bytes_.size())) {
      error = path.string() + ": not a PNG, JPEG, PNM, BMP or TIFF image";
      return false;
    }
    // Never decode into a caller's sub-image; images too small to mark are not worth reusing.
    if (!out.isContinuous() || out.total() * out.elemSize() < kMarks) out.release();
    // imdecode reuses `out` when the size and type match, but when it finds no decoder or cannot
    // read the header it leaves `out` as it was and says nothing. So the reused buffer is marked
    // first: if every mark survives, nothing was decoded.
    uchar* const reused = out.data;
    const size_t bytes = out.total() * out.elemSize();
    std::array<uchar, kMarks> marks{};
    for (size_t k = 0; reused && k < kMarks; ++k) {
      uchar& at = reused[(bytes - 1) * k / (kMarks - 1)];
      at = marks[k] = at ^ static_cast<uchar>(0x5B + 37 * k);  // a different change at each mark
    }
    try {
      // ANYCOLOR: grey files stay grey, colour becomes BGR, always 8-bit. Orientation tags are
      // ignored because calibrations refer to the stored pixels.
      const cv::Mat encoded(1, static_cast<int>(file_bytes_.size()), CV_8U, file_bytes_.data());
      cv::imdecode(encoded, cv::IMREAD_ANYCOLOR | cv::IMREAD_IGNORE_ORIENTATION, &out);
    } catch (const cv::Exception& e) {
      out.release();
      error = path.string() + ": cannot be decoded: " + e.what();
      return false;
    }
    bool untouched = reused && out.data == reused;
    for (size_t k = 0; untouched && k < kMarks; ++k) untouched = reused[(bytes - 1) * k / (kMarks - 1)] == marks[k];
    if (out.empty() || untouched) {
      out.release();
      error = path.string() + ": not a readable image";
      return false;
    }
    return true;
  }
  bool rewind(std::string&) override {
    position_ = begin_ - 1;
    return true;
  }

 private:
  static constexpr size_t kMarks = 16;
  const Dataset& dataset_;
  const int64_t begin_, end_;
  const double stamp_rate_;
  const bool recorded_;
  int64_t position_;
  std::vector<uchar> file_bytes_;
};

class VideoFeed final : public FrameFeed {
 public:
  VideoFeed(fs::path file, int64_t begin, std::optional<int64_t> end, double stamp_rate)
      : file_(std::move(file)), begin_(begin), end_(end), stamp_rate_(stamp_rate) {}

  bool open(std::string& error) {
    capture_.release();
    if (!openCapture(capture_, file_)) {
      error = file_.string() + ": cannot be opened as a video";
      return false;
    }
    index_ = -1;
    last_ns_.reset();
    // Frames before the selection are decoded and dropped: seeking is not exact in every codec.
    for (int64_t i = 0; i < begin_; ++i) {
      if (!capture_.grab()) {
        error = file_.string() + ": start " + std::to_string(begin_) + " is past the end of the video (" +
                std::to_string(i) + " frames)";
        return false;
      }
      ++index_;
    }
    return true;
  }

  bool next(std::string&) override {
    if (end_ && index_ + 1 >= *end_) return false;
    if (!capture_.grab()) return false;
    ++index_;
    // The container's time of this frame; made from the rate when the backend has none.
    const double msec = capture_.get(cv::CAP_PROP_POS_MSEC);
    int64_t ns = std::isfinite(msec) ? std::llround(msec * 1e6) : -1;
    if (ns < 0 || (last_ns_ && ns <= *last_ns_))
      ns = last_ns_ ? *last_ns_ + nsFromRate(1, stamp_rate_) : nsFromRate(index_, stamp_rate_);
    last_ns_ = ns;
    timestamp_ns_ = ns;
    return true;
  }
  int64_t index() const override { return index_; }
  int64_t timestampNs() const override { return timestamp_ns_; }
  bool decode(cv::Mat& out, std::string& error) override {
    try {
      if (!capture_.retrieve(out) || out.empty()) {
        error = file_.string() + ": frame " + std::to_string(index_) + " cannot be decoded";
        return false;
      }
      if (out.depth() != CV_8U || (out.channels() != 1 && out.channels() != 3)) {
        cv::Mat converted;
        if (out.depth() != CV_8U)
          out.convertTo(converted, CV_8U, out.depth() == CV_16U ? 1.0 / 256 : 1.0);
        else
          converted = out;
        if (converted.channels() == 4) cv::cvtColor(converted, converted, cv::COLOR_BGRA2BGR);
        out = converted;
      }
    } catch (const cv::Exception& e) {
      error = file_.string() + ": frame " + std::to_string(index_) + ": " + e.what();
      return false;
    }
    return true;
  }
  bool rewind(std::string& error) override { return open(error); }

 private:
  const fs::path file_;
  const int64_t begin_;
  const std::optional<int64_t> end_;
  const double stamp_rate_;
  cv::VideoCapture capture_;
  int64_t index_ = -1;
  int64_t timestamp_ns_ = 0;
  std::optional<int64_t> last_ns_;
};

std::string checkOptions(const ReplayOptions& options) {
  if (!std::isfinite(options.fps) || options.fps < 0) return "fps must be a positive number";
  if (options.pacing == Pacing::FixedRate && options.fps <= 0) return "fixed-rate pacing needs fps > 0";
  if (options.start < 0) return "start " + std::to_string(options.start) + " is negative";
  if (options.end && *options.end <= options.start)
    return "end " + std::to_string(*options.end) + " is not after start " + std::to_string(options.start) +
           " (end is exclusive)";
  return {};
}

}  // namespace

const char* toString(Pacing pacing) {
  switch (pacing) {
    case Pacing::Recorded: return "recorded";
    case Pacing::Fast: return "fast";
    case Pacing::FixedRate: return "fixed-rate";
  }
  return "unknown";
}

ReplaySource::~ReplaySource() = default;

Result<std::unique_ptr<ReplaySource>> ReplaySource::fromDataset(Dataset dataset, const ReplayOptions& options) {
  if (std::string why = checkOptions(options); !why.empty()) return Failure{why};
  const auto count = static_cast<int64_t>(dataset.views.size());
  if (count == 0) return Failure{dataset.origin.string() + ": the dataset has no views"};
  if (options.start >= count)
    return Failure{"start " + std::to_string(options.start) + " is past the last frame (" + std::to_string(count) +
                   " frames, indices from 0)"};
  if (options.end && *options.end > count)
    return Failure{"end " + std::to_string(*options.end) + " is past the end (" + std::to_string(count) + " frames)"};
  const int64_t end = options.end.value_or(count);

  std::unique_ptr<ReplaySource> source(new ReplaySource());
  source->options_ = options;
  source->stamp_rate_ = options.fps > 0 ? options.fps : kDefaultReplayFps;
  source->recorded_timestamps_ = dataset.hasTimestamps();
  source->info_.backend = dataset.format;
  source->info_.identity = dataset.origin.string();
  source->info_.intrinsics = dataset.intrinsics;
  source->info_.frame_count = end - options.start;
  source->info_.nominal_fps = source->stamp_rate_;
  if (source->recorded_timestamps_ && end - options.start >= 2) {
    const double span =
        static_cast<double>(*dataset.views[end - 1].timestamp_ns - *dataset.views[options.start].timestamp_ns);
    if (span > 0) source->info_.nominal_fps = (end - options.start - 1) * 1e9 / span;
  }
  if (options.pacing == Pacing::FixedRate) source->info_.nominal_fps = options.fps;
  source->dataset_ = std::move(dataset);
  source->feed_ = std::make_unique<DatasetFeed>(*source->dataset_, options.start, end, source->stamp_rate_);
  return source;
}

Result<std::unique_ptr<ReplaySource>> ReplaySource::fromVideo(const fs::path& file, const ReplayOptions& options,
                                                              std::optional<CameraIntrinsics> intrinsics) {
  if (std::string why = checkOptions(options); !why.empty()) return Failure{why};
  std::error_code ec;
  if (!fs::is_regular_file(file, ec)) return Failure{file.string() + ": no such file"};

  // The container's rate stamps frames when the backend gives no times.
  double container_fps = 0;
  int width = 0, height = 0;
  int64_t container_frames = 0;
  {
    cv::VideoCapture probe;
    try {
      if (!openCapture(probe, file)) return Failure{file.string() + ": cannot be opened as a video"};
    } catch (const cv::Exception& e) {
      return Failure{file.string() + ": cannot be opened as a video: " + e.what()};
    }
    container_fps = probe.get(cv::CAP_PROP_FPS);
    width = static_cast<int>(probe.get(cv::CAP_PROP_FRAME_WIDTH));
    height = static_cast<int>(probe.get(cv::CAP_PROP_FRAME_HEIGHT));
    const double frames = probe.get(cv::CAP_PROP_FRAME_COUNT);
    if (std::isfinite(frames) && frames > 0) container_frames = static_cast<int64_t>(frames);
  }
  const bool known_fps = std::isfinite(container_fps) && container_fps > 0 && container_fps < 1000;
  const double stamp_rate = known_fps ? container_fps : options.fps > 0 ? options.fps : kDefaultReplayFps;

  if (intrinsics) {
    if (intrinsics->width <= 0 || intrinsics->height <= 0) {
      intrinsics->width = width;
      intrinsics->height = height;
    }
    if (intrinsics->width != width || intrinsics->height != height)
      return Failure{file.string() + ": the video is " + std::to_string(width) + "x" + std::to_string(height) +
                     " but the intrinsics are for " + std::to_string(intrinsics->width) + "x" +
                     std::to_string(intrinsics->height)};
    if (std::string why = intrinsics->validationError(); !why.empty()) return Failure{"video intrinsics: " + why};
  }

  auto feed = std::make_unique<VideoFeed>(file, options.start, options.end, stamp_rate);
  std::string error;
  try {
    if (!feed->open(error)) return Failure{error};
  } catch (const cv::Exception& e) {
    return Failure{file.string() + ": " + e.what()};
  }

  std::unique_ptr<ReplaySource> source(new ReplaySource());
  source->options_ = options;
  source->stamp_rate_ = stamp_rate;
  source->recorded_timestamps_ = true;
  source->info_.backend = "video";
  source->info_.identity = file.string();
  source->info_.intrinsics = intrinsics;
  source->info_.nominal_fps = options.pacing == Pacing::FixedRate ? options.fps : stamp_rate;
  if (container_frames > 0) {
    // Containers may count approximately: the end of the stream is what the decoder finds.
    const int64_t end = options.end ? std::min(*options.end, container_frames) : container_frames;
    source->info_.frame_count = std::max<int64_t>(0, end - options.start);
  }
  source->feed_ = std::move(feed);
  return source;
}

const CameraIntrinsics* ReplaySource::intrinsicsOf(int64_t source_index) const {
  if (dataset_) return dataset_->intrinsicsOf(static_cast<size_t>(std::max<int64_t>(source_index, 0)));
  return info_.intrinsics ? &*info_.intrinsics : nullptr;
}

std::optional<WorldToCamera> ReplaySource::groundTruthPose(int64_t source_index) const {
  if (!dataset_ || source_index < 0 || source_index >= static_cast<int64_t>(dataset_->views.size()))
    return std::nullopt;
  return dataset_->views[source_index].ground_truth;
}

ReadStatus ReplaySource::fail(std::string message) {
  error_ = std::move(message);
  failed_ = true;
  return ReadStatus::Error;
}

void ReplaySource::schedulePending() {
  // A frame is due its recorded (or fixed-rate) interval after the previous one's due time, so
  // decoding time does not accumulate; when the reader has fallen far behind (it paused), the
  // schedule restarts from now instead of bursting to catch up.
  constexpr auto kMaxLateness = std::chrono::milliseconds(500);
  pending_pacing_ns_ = options_.pacing == Pacing::FixedRate ? nsFromRate(static_cast<int64_t>(sequence_), options_.fps)
                                                            : pending_raw_ns_ + loop_offset_ns_;
  const Clock::time_point now = Clock::now();
  if (!delivered_any_) {
    pending_due_ = now;
    return;
  }
  pending_due_ = last_due_ + std::chrono::nanoseconds(pending_pacing_ns_ - last_pacing_ns_);
  if (pending_due_ + kMaxLateness < now) pending_due_ = now;
}

ReadStatus ReplaySource::read(ImageFrame& frame, std::chrono::milliseconds timeout) {
  if (failed_) return ReadStatus::Error;
  std::string error;
  if (!pending_) {
    if (ended_) return ReadStatus::EndOfStream;
    if (!feed_->next(error)) {
      if (!error.empty()) return fail(error);
      if (!options_.loop || pass_frames_ == 0) {
        ended_ = true;
        return ReadStatus::EndOfStream;
      }
      // The next pass starts one mean frame interval after this one ended.
      const int64_t span = pass_last_ns_ - pass_first_ns_;
      const int64_t gap = pass_frames_ >= 2 ? span / (pass_frames_ - 1) : nsFromRate(1, stamp_rate_);
      loop_offset_ns_ += span + std::max<int64_t>(gap, 1);
      pass_frames_ = 0;
      if (!feed_->rewind(error) || !feed_->next(error))
        return fail(error.empty() ? "the replay could not start its next loop" : error);
    }
    pending_ = true;
    pending_index_ = feed_->index();
    pending_raw_ns_ = feed_->timestampNs();
    if (options_.pacing != Pacing::Fast) schedulePending();
  }

  if (options_.pacing != Pacing::Fast) {
    const Clock::time_point now = Clock::now();
    if (pending_due_ > now) {
      if (pending_due_ - now > timeout) {
        std::this_thread::sleep_for(std::max(timeout, std::chrono::milliseconds(0)));
        return ReadStatus::Timeout;
      }
      std::this_thread::sleep_until(pending_due_);
    }
  }

  // Writing into a buffer someone else still holds (an earlier frame kept by the caller, a
  // device buffer) would change their pixels: take a fresh one instead.
  if (frame.buffer_owner || (frame.image.u && frame.image.u->refcount > 1)) frame.image.release();
  frame.buffer_owner.reset();
  // One unreadable frame is passed over (Skipped), not the end of the replay: a recording with one
  // corrupt file still plays. A pass in which every frame is skipped ends it. A frame that does not
  // fit its calibration is an Error: the calibration, not the frame, is wrong.
  if (!feed_->decode(frame.image, error)) {
    error_ = "frame " + std::to_string(pending_index_) + " skipped: " + error;
    ++frames_skipped_;
    pending_ = false;
    return ReadStatus::Skipped;
  }
  if (const CameraIntrinsics* c = intrinsicsOf(pending_index_);
      c && (frame.image.cols != c->width || frame.image.rows != c->height)) {
    const std::string name =
        dataset_ ? dataset_->views[pending_index_].image_path.string() : "frame " + std::to_string(pending_index_);
    return fail(name + " is " + std::to_string(frame.image.cols) + "x" + std::to_string(frame.image.rows) +
                " but its calibration is for " + std::to_string(c->width) + "x" + std::to_string(c->height));
  }
  frame.timestamp_ns = pending_raw_ns_ + loop_offset_ns_;
  frame.sequence = sequence_++;
  frame.source_index = pending_index_;

  if (pass_frames_ == 0) pass_first_ns_ = pending_raw_ns_;
  pass_last_ns_ = pending_raw_ns_;
  ++pass_frames_;
  last_due_ = pending_due_;
  last_pacing_ns_ = pending_pacing_ns_;
  delivered_any_ = true;
  pending_ = false;
  return ReadStatus::Frame;
}

}  // namespace diminish::hal
