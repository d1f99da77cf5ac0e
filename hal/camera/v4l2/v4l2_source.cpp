// V4L2 capture. Frames hold their driver buffer (ImageFrame::buffer_owner -> DeviceBuffer) and
// give it back to the driver when released; GREY and BGR24 frames wrap the mapped buffer without
// a copy, the other formats are converted once into the frame's own (reused) image.
#include "hal/camera/v4l2/v4l2_source.h"

#include <fcntl.h>
#include <linux/videodev2.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <mutex>
#include <thread>

#include "hal/camera/datasets/readers.h"
#include "hal/camera/device_buffer.h"
#include "hal/common/errno_text.h"
#include "hal/common/ioctl.h"
#include "hal/common/monotonic_clock.h"
#include "hal/common/pixel_conversion.h"

namespace diminish::hal {

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

// errno values that mean the device went away (unplugged, unbound, driver removed).
bool isGone(int err) { return err == ENODEV || err == ENXIO; }

struct Capabilities {
  std::string card, bus, driver;
  bool capture = false, streaming = false;
};

std::optional<Capabilities> queryCapabilities(int fd) {
  v4l2_capability cap{};
  if (xioctl(fd, VIDIOC_QUERYCAP, &cap) < 0) return std::nullopt;
  const uint32_t caps = (cap.capabilities & V4L2_CAP_DEVICE_CAPS) ? cap.device_caps : cap.capabilities;
  Capabilities c;
  c.card = reinterpret_cast<const char*>(cap.card);
  c.bus = reinterpret_cast<const char*>(cap.bus_info);
  c.driver = reinterpret_cast<const char*>(cap.driver);
  c.capture = caps & V4L2_CAP_VIDEO_CAPTURE;
  c.streaming = caps & V4L2_CAP_STREAMING;
  return c;
}

// /dev/video* in natural order.
std::vector<std::string> videoNodes() {
  std::vector<std::string> nodes;
  std::error_code ec;
  for (fs::directory_iterator it("/dev", ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (name.starts_with("video") && name.size() > 5) nodes.push_back(it->path().string());
  }
  std::sort(nodes.begin(), nodes.end(), [](const std::string& a, const std::string& b) { return naturalLess(a, b); });
  return nodes;
}

std::vector<uint32_t> offeredFormats(int fd) {
  std::vector<uint32_t> codes;
  for (uint32_t i = 0;; ++i) {
    v4l2_fmtdesc d{};
    d.index = i;
    d.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    if (xioctl(fd, VIDIOC_ENUM_FMT, &d) < 0) break;
    codes.push_back(d.pixelformat);
  }
  return codes;
}

// The size the device offers nearest to the request (the request itself when it lists none).
std::pair<int, int> nearestSize(int fd, uint32_t code, int want_w, int want_h) {
  v4l2_frmsizeenum s{};
  s.pixel_format = code;
  if (xioctl(fd, VIDIOC_ENUM_FRAMESIZES, &s) < 0) return {want_w, want_h};
  if (s.type != V4L2_FRMSIZE_TYPE_DISCRETE) {
    const auto& sw = s.stepwise;
    auto snap = [](int v, uint32_t lo, uint32_t hi, uint32_t step) {
      v = std::clamp<int>(v, int(lo), int(hi));
      if (step > 1) v = int(lo + (uint32_t(v) - lo) / step * step);
      return v;
    };
    return {snap(want_w, sw.min_width, sw.max_width, sw.step_width),
            snap(want_h, sw.min_height, sw.max_height, sw.step_height)};
  }
  std::pair<int, int> best{int(s.discrete.width), int(s.discrete.height)};
  long best_cost = -1;
  for (s.index = 0; xioctl(fd, VIDIOC_ENUM_FRAMESIZES, &s) == 0; ++s.index) {
    const long cost = std::labs(long(s.discrete.width) - want_w) + std::labs(long(s.discrete.height) - want_h);
    if (best_cost < 0 || cost < best_cost) {
      best_cost = cost;
      best = {int(s.discrete.width), int(s.discrete.height)};
    }
  }
  return best;
}

// The frame interval nearest to `fps` that the device lists for this format and size; 1/fps when it lists none.
v4l2_fract nearestInterval(int fd, uint32_t code, int w, int h, double fps) {
  v4l2_fract want{1000, uint32_t(std::lround(std::max(fps, 0.1) * 1000))};
  v4l2_frmivalenum iv{};
  iv.pixel_format = code;
  iv.width = uint32_t(w);
  iv.height = uint32_t(h);
  if (xioctl(fd, VIDIOC_ENUM_FRAMEINTERVALS, &iv) < 0 || iv.type != V4L2_FRMIVAL_TYPE_DISCRETE) return want;
  v4l2_fract best = iv.discrete;
  double best_cost = -1;
  for (iv.index = 0; xioctl(fd, VIDIOC_ENUM_FRAMEINTERVALS, &iv) == 0; ++iv.index) {
    if (iv.discrete.numerator == 0) continue;
    const double cost = std::abs(double(iv.discrete.denominator) / iv.discrete.numerator - fps);
    if (best_cost < 0 || cost < best_cost) {
      best_cost = cost;
      best = iv.discrete;
    }
  }
  return best;
}

// --- Buffers ------------------------------------------------------------------------------------

// Memory for the shared_ptr control block of one buffer's lease, so that handing a buffer to a
// frame allocates nothing. Kept apart from the Stream: the control block is freed after its
// deleter (which may drop the last Stream reference) has run.
struct LeaseStorage {
  static constexpr size_t kBytes = 128;
  struct Block {
    alignas(std::max_align_t) unsigned char bytes[kBytes];
    std::atomic<bool> busy{false};
  };
  explicit LeaseStorage(size_t n) : blocks(n) {}
  std::vector<Block> blocks;
};

template <typename T>
struct LeaseAllocator {
  using value_type = T;
  std::shared_ptr<LeaseStorage> storage;
  int index = 0;
  LeaseAllocator(std::shared_ptr<LeaseStorage> s, int i) : storage(std::move(s)), index(i) {}
  template <typename U>
  LeaseAllocator(const LeaseAllocator<U>& other) : storage(other.storage), index(other.index) {}
  T* allocate(size_t n) {
    auto& block = storage->blocks[size_t(index)];
    if (n * sizeof(T) <= LeaseStorage::kBytes && !block.busy.exchange(true)) return reinterpret_cast<T*>(block.bytes);
    return static_cast<T*>(::operator new(n * sizeof(T)));  // only if a lease outlives its buffer's next use
  }
  void deallocate(T* p, size_t) {
    auto& block = storage->blocks[size_t(index)];
    if (reinterpret_cast<unsigned char*>(p) == block.bytes)
      block.busy.store(false);
    else
      ::operator delete(p);
  }
  template <typename U>
  bool operator==(const LeaseAllocator<U>& o) const { return storage == o.storage && index == o.index; }
};

// One open device with its mapped buffers. Frames keep it alive through their leases, so it is
// unmapped only when the last frame that points into it is gone (even after an unplug).
struct Stream {
  struct Slot {
    void* map = MAP_FAILED;
    size_t length = 0;
    bool queued = false;
    bool leased = false;
    DeviceBuffer buffer;
  };
  int fd = -1;
  std::string path;
  std::vector<Slot> slots;
  std::shared_ptr<LeaseStorage> lease_storage;
  std::mutex mutex;  // slots' queued/leased flags and QBUF, which leases do from any thread
  bool streaming = false;
  bool gone = false;

  ~Stream() {
    if (fd >= 0 && streaming && !gone) {
      int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      xioctl(fd, VIDIOC_STREAMOFF, &type);
    }
    for (auto& s : slots) {
      if (s.buffer.dmabuf_fd >= 0) close(s.buffer.dmabuf_fd);
      if (s.map != MAP_FAILED) munmap(s.map, s.length);
    }
    if (fd >= 0) close(fd);
  }

  // Caller holds `mutex`. False with errno on failure.
  bool queueLocked(int index) {
    v4l2_buffer b{};
    b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    b.memory = V4L2_MEMORY_MMAP;
    b.index = uint32_t(index);
    if (xioctl(fd, VIDIOC_QBUF, &b) < 0) return false;
    slots[size_t(index)].queued = true;
    return true;
  }
  int queuedCount() {
    std::lock_guard lock(mutex);
    return int(std::count_if(slots.begin(), slots.end(), [](const Slot& s) { return s.queued; }));
  }
};

// The deleter of a frame's lease: gives the buffer back to the driver (unless the stream stopped
// or the device went away; a restart queues every buffer no frame holds).
struct Requeue {
  std::shared_ptr<Stream> stream;
  int index;
  void operator()(const DeviceBuffer*) const {
    std::lock_guard lock(stream->mutex);
    auto& slot = stream->slots[size_t(index)];
    slot.leased = false;
    if (stream->streaming && !stream->gone && !slot.queued) stream->queueLocked(index);
  }
};

// --- Controls -----------------------------------------------------------------------------------

struct ControlIds {
  uint32_t value;      // the manual value
  uint32_t automatic;  // its auto mode
  double scale;        // interface units per device unit (exposure: 100 us per step)
};

ControlIds idsOf(CameraControl c) {
  switch (c) {
    case CameraControl::Exposure: return {V4L2_CID_EXPOSURE_ABSOLUTE, V4L2_CID_EXPOSURE_AUTO, 100.0};
    case CameraControl::Gain: return {V4L2_CID_GAIN, V4L2_CID_AUTOGAIN, 1.0};
    case CameraControl::WhiteBalance:
      return {V4L2_CID_WHITE_BALANCE_TEMPERATURE, V4L2_CID_AUTO_WHITE_BALANCE, 1.0};
    case CameraControl::Focus: return {V4L2_CID_FOCUS_ABSOLUTE, V4L2_CID_FOCUS_AUTO, 1.0};
  }
  return {0, 0, 1.0};
}

constexpr CameraControl kAllControls[] = {CameraControl::Exposure, CameraControl::Gain, CameraControl::WhiteBalance,
                                          CameraControl::Focus};

std::optional<v4l2_queryctrl> queryControl(int fd, uint32_t id) {
  v4l2_queryctrl q{};
  q.id = id;
  if (xioctl(fd, VIDIOC_QUERYCTRL, &q) < 0 || (q.flags & V4L2_CTRL_FLAG_DISABLED)) return std::nullopt;
  return q;
}

std::optional<int32_t> getControl(int fd, uint32_t id) {
  v4l2_control c{};
  c.id = id;
  if (xioctl(fd, VIDIOC_G_CTRL, &c) < 0) return std::nullopt;
  return c.value;
}

bool setRaw(int fd, uint32_t id, int32_t value) {
  v4l2_control c{};
  c.id = id;
  c.value = value;
  return xioctl(fd, VIDIOC_S_CTRL, &c) == 0;
}

// The "manual" value of an auto control: the exposure menu has its own, the others are booleans.
int32_t manualOf(uint32_t auto_id) { return auto_id == V4L2_CID_EXPOSURE_AUTO ? V4L2_EXPOSURE_MANUAL : 0; }

// --- The source ---------------------------------------------------------------------------------

class V4l2Source final : public CameraSource {
 public:
  V4l2Source(V4l2Selector selector, LiveCameraOptions options, V4l2Recovery recovery,
             std::optional<PixelFormat> requested)
      : selector_(std::move(selector)), options_(std::move(options)), recovery_(recovery), requested_(requested) {
    info_.backend = "v4l2";
    info_.identity = describe(selector_);
    info_.nominal_fps = options_.fps;
  }
  ~V4l2Source() override { unlockControls(); }

  enum class Opened { Yes, Missing, Fatal };

  Opened open() {
    next_open_ = Clock::now() + std::chrono::milliseconds(recovery_.reopen_interval_ms);
    std::string path;
    int fd = -1;
    Capabilities caps;
    if (selector_.kind == V4l2Selector::Kind::Path) {
      path = selector_.value;
      fd = ::open(path.c_str(), O_RDWR | O_NONBLOCK | O_CLOEXEC);
      if (fd < 0) return missing(errnoText(path, errno));
      auto c = queryCapabilities(fd);
      if (!c) {
        const int err = errno;
        close(fd);
        return isGone(err) ? missing(errnoText(path, err)) : fatal(errnoText(path + ": VIDIOC_QUERYCAP", err));
      }
      caps = *c;
      if (!caps.capture) {
        close(fd);
        // A v4l2loopback device becomes a capture device only once its writer streams.
        return missing(path + " is not a video capture device (yet)");
      }
    } else {
      for (const std::string& node : videoNodes()) {
        const int candidate = ::open(node.c_str(), O_RDWR | O_NONBLOCK | O_CLOEXEC);
        if (candidate < 0) continue;
        auto c = queryCapabilities(candidate);
        const bool match = c && c->capture &&
                           (selector_.kind == V4l2Selector::Kind::Any ||
                            (selector_.kind == V4l2Selector::Kind::Card && c->card == selector_.value) ||
                            (selector_.kind == V4l2Selector::Kind::Bus && c->bus == selector_.value));
        if (match) {
          fd = candidate;
          path = node;
          caps = *c;
          break;
        }
        close(candidate);
      }
      if (fd < 0) return missing("no video capture device with " + describe(selector_));
    }
    if (!caps.streaming) {
      close(fd);
      return fatal(path + " (" + caps.card + ") has no streaming I/O");
    }

    auto stream = std::make_shared<Stream>();
    stream->fd = fd;
    stream->path = path;
    if (const Opened r = negotiate(*stream, caps); r != Opened::Yes) return r;
    if (const Opened r = allocateAndStart(*stream); r != Opened::Yes) return r;
    stream_ = std::move(stream);
    card_ = caps.card;
    bus_ = caps.bus;
    info_.identity = "card=" + caps.card + " bus=" + caps.bus;
    have_driver_sequence_ = false;
    last_frame_ = Clock::now();
    stall_reported_ = false;
    if (locked_) applyLock();  // a camera that came back keeps the lock it had
    error_.clear();
    return Opened::Yes;
  }

  const SourceInfo& info() const override { return info_; }
  std::string lastError() const override { return error_; }

  ReadStatus read(ImageFrame& frame, std::chrono::milliseconds timeout) override {
    frame.buffer_owner.reset();  // the previous frame's buffer goes back to the driver first
    if (fatal_) return ReadStatus::Error;
    const auto deadline = Clock::now() + timeout;
    if (!stream_) {
      // The reopen loop: one attempt per interval, waiting for it within the caller's timeout.
      const auto now = Clock::now();
      if (now < next_open_) {
        if (next_open_ > deadline) {
          std::this_thread::sleep_until(deadline);
          return ReadStatus::NoCamera;
        }
        std::this_thread::sleep_until(next_open_);
      }
      const Opened r = open();
      if (r == Opened::Fatal) return ReadStatus::Error;
      if (r == Opened::Missing) return ReadStatus::NoCamera;
    }
    for (;;) {
      if (stream_->queuedCount() == 0) {
        error_ = "every capture buffer is held by a frame; release frames before reading more";
        std::this_thread::sleep_until(deadline);
        return ReadStatus::Timeout;
      }
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now());
      pollfd p{stream_->fd, POLLIN, 0};
      const int r = poll(&p, 1, int(std::max<int64_t>(0, left.count())));
      if (r < 0 && errno != EINTR) return unplugged(errnoText("poll", errno));
      if (r == 0) return timedOut();
      if (r < 0) continue;
      const ReadStatus status = dequeueFreshest(frame);
      if (status != ReadStatus::Timeout) return status;
      if (Clock::now() >= deadline) return timedOut();  // woken without a buffer (error buffers only)
    }
  }

  ControlState control(CameraControl which) const override {
    ControlState s;
    if (!stream_) return s;
    const ControlIds ids = idsOf(which);
    const int fd = stream_->fd;
    const auto value_q = queryControl(fd, ids.value);
    const auto auto_q = queryControl(fd, ids.automatic);
    s.supported = value_q || auto_q;
    if (auto_q)
      if (auto v = getControl(fd, ids.automatic)) s.automatic = *v != manualOf(ids.automatic);
    if (value_q)
      if (auto v = getControl(fd, ids.value)) s.value = *v * ids.scale;
    return s;
  }

  bool setControl(CameraControl which, double value) override {
    if (!stream_) return failControl(std::string(toString(which)) + ": no camera");
    const ControlIds ids = idsOf(which);
    const int fd = stream_->fd;
    const auto value_q = queryControl(fd, ids.value);
    if (!value_q) return failControl(std::string(toString(which)) + ": the camera has no manual control for it");
    const long raw = std::lround(value / ids.scale);
    if (raw < value_q->minimum || raw > value_q->maximum)
      return failControl(std::string(toString(which)) + ": " + std::to_string(value) + " is outside the device's " +
                         std::to_string(value_q->minimum * ids.scale) + ".." +
                         std::to_string(value_q->maximum * ids.scale));
    if (queryControl(fd, ids.automatic) && !setRaw(fd, ids.automatic, manualOf(ids.automatic)))
      return failControl(errnoText(std::string(toString(which)) + ": cannot switch auto off", errno));
    if (!setRaw(fd, ids.value, int32_t(raw)))
      return failControl(errnoText(std::string(toString(which)) + ": cannot set the value", errno));
    return true;
  }

  std::vector<std::string> lockControls() override {
    std::vector<std::string> missing_controls;
    if (!stream_) {
      for (CameraControl c : kAllControls) missing_controls.push_back(toString(c));
      return missing_controls;
    }
    if (!locked_) {
      saved_.clear();
      const int fd = stream_->fd;
      for (CameraControl c : kAllControls) {
        const ControlIds ids = idsOf(c);
        Saved s{c, std::nullopt, std::nullopt};
        if (queryControl(fd, ids.automatic)) s.automatic = getControl(fd, ids.automatic);
        if (queryControl(fd, ids.value)) s.value = getControl(fd, ids.value);
        if (s.automatic || s.value) saved_.push_back(s);
      }
      locked_ = true;
    }
    applyLock();
    for (CameraControl c : kAllControls)
      if (std::none_of(saved_.begin(), saved_.end(), [c](const Saved& s) { return s.which == c; }))
        missing_controls.push_back(toString(c));
    return missing_controls;
  }

  void unlockControls() override {
    if (!locked_) return;
    locked_ = false;
    if (!stream_) return;
    const int fd = stream_->fd;
    for (const Saved& s : saved_) {
      const ControlIds ids = idsOf(s.which);
      // A manual value first (it may be refused while auto is on), then the auto mode.
      if (s.value && (!s.automatic || *s.automatic == manualOf(ids.automatic))) setRaw(fd, ids.value, *s.value);
      if (s.automatic) setRaw(fd, ids.automatic, *s.automatic);
    }
  }

 private:
  struct Saved {
    CameraControl which;
    std::optional<int32_t> automatic, value;
  };

  Opened missing(std::string why) {
    error_ = std::move(why);
    return Opened::Missing;
  }
  Opened fatal(std::string why) {
    error_ = std::move(why);
    fatal_ = true;
    return Opened::Fatal;
  }
  bool failControl(std::string why) {
    error_ = std::move(why);
    return false;
  }

  // Auto off for every saved control, and the manual value read back and written again.
  void applyLock() {
    const int fd = stream_->fd;
    for (const Saved& s : saved_) {
      const ControlIds ids = idsOf(s.which);
      if (s.automatic) setRaw(fd, ids.automatic, manualOf(ids.automatic));
      if (s.value)
        if (auto now = getControl(fd, ids.value)) setRaw(fd, ids.value, *now);
    }
  }

  Opened negotiate(Stream& stream, const Capabilities& caps) {
    const int fd = stream.fd;
    const std::vector<uint32_t> offered = offeredFormats(fd);
    auto isOffered = [&](PixelFormat f) { return std::find(offered.begin(), offered.end(), fourccOf(f)) != offered.end(); };
    std::optional<PixelFormat> chosen;
    if (requested_) {
      if (!isOffered(*requested_) && !offered.empty()) {
        std::string list;
        for (uint32_t c : offered) list += (list.empty() ? "" : ", ") + fourccToString(c);
        return fatal(stream.path + " (" + caps.card + ") does not offer " + toString(*requested_) + " (it offers " +
                     list + ")");
      }
      chosen = requested_;
    } else {
      for (PixelFormat f : capturePreference())
        if (isOffered(f)) {
          chosen = f;
          break;
        }
    }
    if (!chosen) {
      std::string list;
      for (uint32_t c : offered) list += (list.empty() ? "" : ", ") + fourccToString(c);
      if (offered.empty()) return missing(stream.path + " lists no capture formats (yet)");
      return fatal(stream.path + " (" + caps.card + ") offers only " + list +
                   ": none of YUYV, UYVY, NV12, GREY, RGB24, BGR24, MJPEG");
    }
    const auto [w, h] = nearestSize(fd, fourccOf(*chosen), options_.width, options_.height);
    v4l2_format fmt{};
    fmt.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    fmt.fmt.pix.width = uint32_t(w);
    fmt.fmt.pix.height = uint32_t(h);
    fmt.fmt.pix.pixelformat = fourccOf(*chosen);
    fmt.fmt.pix.field = V4L2_FIELD_NONE;
    if (xioctl(fd, VIDIOC_S_FMT, &fmt) < 0) {
      const int err = errno;
      // A loopback whose writer fixed the format may refuse S_FMT: take what it has.
      if (xioctl(fd, VIDIOC_G_FMT, &fmt) < 0) return isGone(err) ? missing(errnoText("VIDIOC_S_FMT", err))
                                                                  : fatal(errnoText(stream.path + ": VIDIOC_S_FMT", err));
    }
    const auto got = pixelFormatFromFourcc(fmt.fmt.pix.pixelformat);
    if (!got) return fatal(stream.path + ": the driver chose " + fourccToString(fmt.fmt.pix.pixelformat) +
                           ", which diminish cannot convert");
    format_ = *got;
    width_ = int(fmt.fmt.pix.width);
    height_ = int(fmt.fmt.pix.height);
    stride_ = fmt.fmt.pix.bytesperline ? int(fmt.fmt.pix.bytesperline) : minimalStride(format_, width_);

    v4l2_streamparm parm{};
    parm.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    if (xioctl(fd, VIDIOC_G_PARM, &parm) == 0 && (parm.parm.capture.capability & V4L2_CAP_TIMEPERFRAME)) {
      parm.parm.capture.timeperframe = nearestInterval(fd, fourccOf(format_), width_, height_, options_.fps);
      xioctl(fd, VIDIOC_S_PARM, &parm);  // best effort: some drivers fix the rate
    }
    double fps = 0;
    if (xioctl(fd, VIDIOC_G_PARM, &parm) == 0 && parm.parm.capture.timeperframe.numerator)
      fps = double(parm.parm.capture.timeperframe.denominator) / parm.parm.capture.timeperframe.numerator;
    info_.nominal_fps = fps;
    char text[160];
    std::snprintf(text, sizeof text, "%s %s %dx%d @%.3g", stream.path.c_str(), toString(format_), width_, height_, fps);
    info_.stream = text;
    return Opened::Yes;
  }

  Opened allocateAndStart(Stream& stream) {
    const int fd = stream.fd;
    v4l2_requestbuffers req{};
    req.count = uint32_t(std::max(2, recovery_.buffer_count));
    req.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    req.memory = V4L2_MEMORY_MMAP;
    if (xioctl(fd, VIDIOC_REQBUFS, &req) < 0) {
      const int err = errno;
      return isGone(err) || err == EBUSY ? missing(errnoText(stream.path + ": VIDIOC_REQBUFS", err))
                                         : fatal(errnoText(stream.path + ": VIDIOC_REQBUFS", err));
    }
    if (req.count < 2) return fatal(stream.path + ": the driver gave " + std::to_string(req.count) + " buffer(s)");
    stream.slots.resize(req.count);
    stream.lease_storage = std::make_shared<LeaseStorage>(req.count);
    for (uint32_t i = 0; i < req.count; ++i) {
      v4l2_buffer b{};
      b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      b.memory = V4L2_MEMORY_MMAP;
      b.index = i;
      if (xioctl(fd, VIDIOC_QUERYBUF, &b) < 0) return missing(errnoText("VIDIOC_QUERYBUF", errno));
      auto& slot = stream.slots[i];
      slot.length = b.length;
      slot.map = mmap(nullptr, b.length, PROT_READ | PROT_WRITE, MAP_SHARED, fd, b.m.offset);
      if (slot.map == MAP_FAILED) return fatal(errnoText(stream.path + ": mmap", errno));
      v4l2_exportbuffer e{};
      e.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      e.index = i;
      e.flags = O_RDONLY | O_CLOEXEC;
      slot.buffer.dmabuf_fd = xioctl(fd, VIDIOC_EXPBUF, &e) == 0 ? e.fd : -1;  // not every driver exports
      slot.buffer.fourcc = fourccOf(format_);
      slot.buffer.width = width_;
      slot.buffer.height = height_;
      slot.buffer.stride = stride_;
      slot.buffer.data = static_cast<const uint8_t*>(slot.map);
      slot.buffer.index = int(i);
    }
    dmabuf_ = !stream.slots.empty() && stream.slots[0].buffer.dmabuf_fd >= 0;
    if (!startStreaming(stream)) return isGone(errno) ? missing(error_) : fatal(error_);
    return Opened::Yes;
  }

  // Queues every buffer no frame holds and starts the stream.
  bool startStreaming(Stream& stream) {
    std::lock_guard lock(stream.mutex);
    for (size_t i = 0; i < stream.slots.size(); ++i)
      if (!stream.slots[i].leased && !stream.slots[i].queued && !stream.queueLocked(int(i))) {
        error_ = errnoText(stream.path + ": VIDIOC_QBUF", errno);
        return false;
      }
    int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    if (xioctl(stream.fd, VIDIOC_STREAMON, &type) < 0) {
      error_ = errnoText(stream.path + ": VIDIOC_STREAMON", errno);
      return false;
    }
    stream.streaming = true;
    return true;
  }

  ReadStatus timedOut() {
    if (Clock::now() - last_frame_ < std::chrono::milliseconds(recovery_.stall_restart_ms)) return ReadStatus::Timeout;
    // A stalled stream: stop and start it again, as a camera that lost sync needs.
    ++restarts_;
    if (!stall_reported_) error_ = "no frame for " + std::to_string(recovery_.stall_restart_ms) + " ms: restarting the stream";
    stall_reported_ = true;
    last_frame_ = Clock::now();
    Stream& s = *stream_;
    {
      std::lock_guard lock(s.mutex);
      int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      if (xioctl(s.fd, VIDIOC_STREAMOFF, &type) < 0 && isGone(errno)) {
        s.gone = true;
      } else {
        s.streaming = false;
        for (auto& slot : s.slots) slot.queued = false;  // STREAMOFF hands every buffer back
      }
    }
    if (s.gone) return unplugged("camera gone (" + s.path + ")");
    have_driver_sequence_ = false;
    // A stream that will not start again is closed and reopened, the more thorough restart.
    if (!startStreaming(s)) return unplugged(error_);
    return ReadStatus::Timeout;
  }

  ReadStatus unplugged(std::string why) {
    if (stream_) {
      std::lock_guard lock(stream_->mutex);
      stream_->gone = true;
    }
    stream_.reset();  // frames still holding buffers keep the mapping until they are released
    error_ = std::move(why);
    next_open_ = Clock::now() + std::chrono::milliseconds(recovery_.reopen_interval_ms);
    return ReadStatus::NoCamera;
  }

  // Dequeues every ready buffer, gives all but the newest back, and hands the newest to `frame`.
  // Timeout when none was ready (only error buffers).
  ReadStatus dequeueFreshest(ImageFrame& frame) {
    Stream& s = *stream_;
    v4l2_buffer newest{};
    bool have = false;
    for (;;) {
      v4l2_buffer b{};
      b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      b.memory = V4L2_MEMORY_MMAP;
      if (xioctl(s.fd, VIDIOC_DQBUF, &b) < 0) {
        const int err = errno;
        if (err == EAGAIN) break;
        if (have) requeue(int(newest.index));
        if (isGone(err) || err == EPIPE || err == EINVAL) return unplugged(errnoText("camera gone (" + s.path + ")", err));
        error_ = errnoText(s.path + ": VIDIOC_DQBUF", err);
        return ReadStatus::Timeout;
      }
      {
        std::lock_guard lock(s.mutex);
        s.slots[b.index].queued = false;
      }
      if (b.flags & V4L2_BUF_FLAG_ERROR) {
        requeue(int(b.index));
        continue;
      }
      if (have) requeue(int(newest.index));
      newest = b;
      have = true;
    }
    if (!have) return ReadStatus::Timeout;
    return deliver(newest, frame);
  }

  void requeue(int index) {
    std::lock_guard lock(stream_->mutex);
    stream_->queueLocked(index);
  }

  ReadStatus deliver(const v4l2_buffer& b, ImageFrame& frame) {
    Stream& s = *stream_;
    auto& slot = s.slots[b.index];
    slot.buffer.bytes_used = b.bytesused ? b.bytesused : slot.length;
    {
      std::lock_guard lock(s.mutex);
      slot.leased = true;
    }
    std::shared_ptr<const DeviceBuffer> lease(&slot.buffer, Requeue{stream_, int(b.index)},
                                              LeaseAllocator<DeviceBuffer>(s.lease_storage, int(b.index)));
    if (format_ == PixelFormat::GREY || format_ == PixelFormat::BGR24) {
      // No conversion needed: the frame wraps the driver's buffer.
      frame.image = cv::Mat(height_, width_, format_ == PixelFormat::GREY ? CV_8UC1 : CV_8UC3,
                            const_cast<uint8_t*>(slot.buffer.data), size_t(stride_));
    } else {
      // Write into the frame's own image only when nothing else shares it (and it is not a wrapper).
      if (!frame.image.u || frame.image.u->refcount > 1) frame.image.release();
      const Result<void> converted =
          convertToMat(format_, slot.buffer.data, slot.buffer.bytes_used, width_, height_, stride_, frame.image);
      if (!converted) {
        error_ = s.path + ": " + converted.error();  // a corrupt frame (a torn MJPEG): skip it, the stream goes on
        return ReadStatus::Timeout;
      }
    }
    const bool monotonic = (b.flags & V4L2_BUF_FLAG_TIMESTAMP_MASK) == V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC &&
                           (b.timestamp.tv_sec || b.timestamp.tv_usec);
    frame.timestamp_ns =
        monotonic ? int64_t(b.timestamp.tv_sec) * 1'000'000'000 + int64_t(b.timestamp.tv_usec) * 1000 : monotonicNowNs();
    uint64_t gap = 0;
    if (have_driver_sequence_ && b.sequence > last_driver_sequence_) gap = b.sequence - last_driver_sequence_ - 1;
    frame.sequence = next_sequence_ + gap;
    next_sequence_ = frame.sequence + 1;
    last_driver_sequence_ = b.sequence;
    have_driver_sequence_ = true;
    frame.source_index = -1;
    frame.buffer_owner = std::move(lease);
    last_frame_ = Clock::now();
    stall_reported_ = false;
    return ReadStatus::Frame;
  }

  V4l2Selector selector_;
  LiveCameraOptions options_;
  V4l2Recovery recovery_;
  std::optional<PixelFormat> requested_;
  SourceInfo info_;
  std::string error_;
  bool fatal_ = false;

  std::shared_ptr<Stream> stream_;
  std::string card_, bus_;
  PixelFormat format_ = PixelFormat::YUYV;
  int width_ = 0, height_ = 0, stride_ = 0;
  bool dmabuf_ = false;
  Clock::time_point next_open_{};
  Clock::time_point last_frame_{};
  bool stall_reported_ = false;
  int restarts_ = 0;

  uint64_t next_sequence_ = 0;
  uint32_t last_driver_sequence_ = 0;
  bool have_driver_sequence_ = false;

  bool locked_ = false;
  std::vector<Saved> saved_;
};

}  // namespace

Result<V4l2Selector> parseV4l2Selector(std::string_view text) {
  V4l2Selector s;
  auto valueAfter = [&](std::string_view prefix) -> std::optional<std::string> {
    if (!text.starts_with(prefix)) return std::nullopt;
    return std::string(text.substr(prefix.size()));
  };
  if (text.empty()) return s;
  if (auto v = valueAfter("card=")) {
    if (v->empty()) return Failure{"v4l2:card= needs a card name (v4l2-ctl --list-devices shows them)"};
    s.kind = V4l2Selector::Kind::Card;
    s.value = *v;
  } else if (auto b = valueAfter("bus=")) {
    if (b->empty()) return Failure{"v4l2:bus= needs a bus info string (v4l2-ctl --info shows it)"};
    s.kind = V4l2Selector::Kind::Bus;
    s.value = *b;
  } else if (text.front() == '/') {
    s.kind = V4l2Selector::Kind::Path;
    s.value = std::string(text);
  } else if (text.starts_with("video") && text.size() > 5 &&
             std::all_of(text.begin() + 5, text.end(), [](char c) { return c >= '0' && c <= '9'; })) {
    s.kind = V4l2Selector::Kind::Path;
    s.value = "/dev/" + std::string(text);
  } else if (text.find('=') != std::string_view::npos) {
    return Failure{"v4l2:" + std::string(text) + ": expected a device path, card=NAME or bus=INFO"};
  } else {
    s.kind = V4l2Selector::Kind::Card;
    s.value = std::string(text);
  }
  return s;
}

std::string describe(const V4l2Selector& selector) {
  switch (selector.kind) {
    case V4l2Selector::Kind::Path: return selector.value;
    case V4l2Selector::Kind::Card: return "card=" + selector.value;
    case V4l2Selector::Kind::Bus: return "bus=" + selector.value;
    case V4l2Selector::Kind::Any: return "the first capture device";
  }
  return {};
}

Result<std::unique_ptr<CameraSource>> openV4l2Source(std::string_view spec, const LiveCameraOptions& options,
                                                     const V4l2Recovery& recovery) {
  auto selector = parseV4l2Selector(spec);
  if (!selector) return Failure{selector.error()};
  std::optional<PixelFormat> requested;
  if (!options.pixel_format.empty()) {
    requested = pixelFormatFromName(options.pixel_format);
    if (!requested)
      return Failure{"unknown pixel format '" + options.pixel_format + "' (YUYV, UYVY, NV12, GREY, RGB24, BGR24, MJPEG)"};
  }
  if (options.width <= 0 || options.height <= 0 || !(options.fps > 0))
    return Failure{"a live camera needs a positive width, height and fps"};
  auto source = std::make_unique<V4l2Source>(*selector, options, recovery, requested);
  if (source->open() == V4l2Source::Opened::Fatal) return Failure{source->lastError()};
  return std::unique_ptr<CameraSource>(std::move(source));
}

std::vector<V4l2DeviceInfo> listV4l2Devices() {
  std::vector<V4l2DeviceInfo> devices;
  for (const std::string& node : videoNodes()) {
    const int fd = ::open(node.c_str(), O_RDWR | O_NONBLOCK | O_CLOEXEC);
    if (fd < 0) continue;
    if (auto caps = queryCapabilities(fd); caps && caps->capture) {
      V4l2DeviceInfo d{node, caps->card, caps->bus, caps->driver, {}};
      for (uint32_t code : offeredFormats(fd)) {
        const auto [w, h] = nearestSize(fd, code, 640, 480);
        d.formats.push_back(fourccToString(code) + " " + std::to_string(w) + "x" + std::to_string(h));
      }
      devices.push_back(std::move(d));
    }
    close(fd);
  }
  return devices;
}

}  // namespace diminish::hal
