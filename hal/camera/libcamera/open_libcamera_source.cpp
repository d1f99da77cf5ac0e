// libcamera capture (Debian's 0.0.3 API). One CameraManager per process (libcamera allows only
// one), shared by every source. Completed requests arrive on libcamera's thread and are only
// queued there; read() takes the freshest, requeues the older ones, and hands the frame out with
// a deleter that requeues its request, so buffers return to the camera when the last copy drops.
#include "hal/camera/libcamera/open_libcamera_source.h"

#include <sys/mman.h>

#include <libcamera/camera.h>
#include <libcamera/camera_manager.h>
#include <libcamera/control_ids.h>
#include <libcamera/formats.h>
#include <libcamera/framebuffer_allocator.h>
#include <libcamera/request.h>
#include <libcamera/stream.h>

#include <algorithm>
#include <condition_variable>
#include <cstdlib>
#include <map>
#include <mutex>
#include <optional>

#include "hal/camera/device_buffer.h"
#include "hal/common/pixel_conversion.h"

namespace diminish::hal {
namespace {

namespace lc = libcamera;
namespace lcc = libcamera::controls;
using Clock = std::chrono::steady_clock;

// The process's CameraManager, started on first use and stopped when the last user goes.
std::shared_ptr<lc::CameraManager> cameraManager(std::string& error) {
  static std::mutex mutex;
  static std::weak_ptr<lc::CameraManager> shared;
  std::lock_guard lock(mutex);
  if (auto manager = shared.lock()) return manager;
  // libcamera logs every configuration step at INFO; keep warnings unless the user asked for more.
  // (libcamera reads this when its logger starts, which is now, before any other libcamera call.)
  setenv("LIBCAMERA_LOG_LEVELS", "*:WARN", /*overwrite=*/0);
  std::shared_ptr<lc::CameraManager> manager(new lc::CameraManager, [](lc::CameraManager* m) {
    m->stop();
    delete m;
  });
  if (const int r = manager->start(); r != 0) {
    error = "libcamera: CameraManager failed to start (" + std::string(strerror(-r)) + ")";
    return nullptr;
  }
  shared = manager;
  return manager;
}

// libcamera pixel formats (DRM fourcc naming: RGB888 is B,G,R in memory) and the one conversion each needs.
std::optional<PixelFormat> conversionFor(const lc::PixelFormat& format) {
  if (format == lc::formats::RGB888) return PixelFormat::BGR24;
  if (format == lc::formats::BGR888) return PixelFormat::RGB24;
  if (format == lc::formats::YUYV) return PixelFormat::YUYV;
  if (format == lc::formats::UYVY) return PixelFormat::UYVY;
  if (format == lc::formats::NV12) return PixelFormat::NV12;
  if (format == lc::formats::R8) return PixelFormat::GREY;
  return std::nullopt;
}

std::optional<lc::PixelFormat> libcameraFormat(PixelFormat format) {
  switch (format) {
    case PixelFormat::BGR24: return lc::formats::RGB888;
    case PixelFormat::RGB24: return lc::formats::BGR888;
    case PixelFormat::YUYV: return lc::formats::YUYV;
    case PixelFormat::UYVY: return lc::formats::UYVY;
    case PixelFormat::NV12: return lc::formats::NV12;
    case PixelFormat::GREY: return lc::formats::R8;
    case PixelFormat::MJPEG: return std::nullopt;
  }
  return std::nullopt;
}

// One mmap of a buffer's dmabuf (all planes of one buffer share it in the pipelines we meet).
struct Mapping {
  void* address = MAP_FAILED;
  size_t length = 0;
  const uint8_t* data = nullptr;  // first plane
  size_t size = 0;                // bytes from `data` to the end of the last plane
  DeviceBuffer device;            // what a held frame's buffer_owner points to
};

// Everything the camera and the frames handed out share. Frames keep it alive, so the mappings
// they point into outlive the source object; `running` stops them requeueing into a stopped camera.
struct Session : std::enable_shared_from_this<Session> {
  std::shared_ptr<lc::CameraManager> manager;
  std::shared_ptr<lc::Camera> camera;
  std::unique_ptr<lc::CameraConfiguration> config;
  lc::Stream* stream = nullptr;
  std::unique_ptr<lc::FrameBufferAllocator> allocator;
  std::vector<std::unique_ptr<lc::Request>> requests;
  std::map<const lc::FrameBuffer*, Mapping> mappings;

  std::mutex mutex;
  std::condition_variable completed_cv;
  // Both sized to the request count at allocation, so the frame path allocates nothing.
  std::vector<lc::Request*> completed, older;
  std::vector<char> held;  // by request cookie: a frame still holds its buffer
  bool running = false;
  bool disconnected = false;
  lc::ControlList pending_controls;  // applied to the next requeued request

  ~Session() {
    stop();
    requests.clear();
    for (auto& [buffer, m] : mappings)
      if (m.address != MAP_FAILED) munmap(m.address, m.length);
    allocator.reset();
    if (camera) camera->release();
  }

  void onCompleted(lc::Request* request) {
    if (request->status() == lc::Request::RequestCancelled) return;
    {
      std::lock_guard lock(mutex);
      completed.push_back(request);
    }
    completed_cv.notify_one();
  }
  void onDisconnected() {
    {
      std::lock_guard lock(mutex);
      disconnected = true;
    }
    completed_cv.notify_one();
  }

  // Back to the camera with its buffer, carrying any control changes made since.
  void requeue(lc::Request* request, bool release_hold = false) {
    std::lock_guard lock(mutex);
    if (release_hold) held[request->cookie()] = 0;
    if (!running) return;
    request->reuse(lc::Request::ReuseBuffers);
    for (const auto& [id, value] : pending_controls) request->controls().set(id, value);
    pending_controls.clear();
    camera->queueRequest(request);
  }

  bool start(const lc::ControlList* controls, std::string& error) {
    {
      std::lock_guard lock(mutex);
      completed.clear();
    }
    if (const int r = camera->start(controls); r != 0) {
      error = "libcamera: cannot start camera " + camera->id() + ": " + strerror(-r);
      return false;
    }
    std::lock_guard lock(mutex);
    running = true;
    for (auto& request : requests) {
      if (held[request->cookie()]) continue;  // its frame requeues it when released
      request->reuse(lc::Request::ReuseBuffers);
      if (const int r = camera->queueRequest(request.get()); r != 0) {
        error = "libcamera: cannot queue a request: " + std::string(strerror(-r));
        return false;
      }
    }
    return true;
  }

  void stop() {
    {
      std::lock_guard lock(mutex);
      if (!running) return;
      running = false;
    }
    camera->stop();  // cancels what is queued; onCompleted drops cancelled requests
    std::lock_guard lock(mutex);
    completed.clear();
  }
};

class LibcameraSource final : public CameraSource {
 public:
  LibcameraSource(std::string id, LiveCameraOptions options) : requested_id_(std::move(id)), options_(std::move(options)) {}
  // Frames still held keep the session (and their mappings) alive, but the camera stops now.
  ~LibcameraSource() override {
    if (session_) session_->stop();
  }

  const SourceInfo& info() const override { return info_; }
  std::string lastError() const override { return error_; }

  // Opens, configures, allocates and starts; false with error_.
  bool open() {
    session_.reset();
    auto s = std::make_shared<Session>();
    s->manager = cameraManager(error_);
    if (!s->manager) return false;
    const auto cameras = s->manager->cameras();
    if (requested_id_.empty()) {
      if (cameras.empty()) {
        error_ = "libcamera: no camera found";
        return false;
      }
      s->camera = cameras.front();
    } else {
      s->camera = s->manager->get(requested_id_);
      if (!s->camera) {
        std::string ids;
        for (const auto& c : cameras) ids += (ids.empty() ? "" : ", ") + c->id();
        error_ = "libcamera: no camera '" + requested_id_ + "' (cameras: " + (ids.empty() ? "none" : ids) + ")";
        return false;
      }
    }
    lc::Camera& camera = *s->camera;
    if (const int r = camera.acquire(); r != 0) {
      error_ = "libcamera: camera " + camera.id() + " is in use (" + strerror(-r) + ")";
      s->camera.reset();
      return false;
    }
    if (!configure(*s) || !allocate(*s)) return false;
    camera.requestCompleted.connect(s.get(), &Session::onCompleted);
    camera.disconnected.connect(s.get(), &Session::onDisconnected);
    lc::ControlList start_controls(camera.controls());
    if (options_.fps > 0 && camera.controls().count(&lcc::FrameDurationLimits)) {
      const int64_t frame_us = int64_t(1e6 / options_.fps);
      start_controls.set(lcc::FrameDurationLimits, {frame_us, frame_us});
    }
    if (!s->start(&start_controls, error_)) return false;
    info_.backend = "libcamera";
    info_.identity = camera.id();
    info_.nominal_fps = camera.controls().count(&lcc::FrameDurationLimits) ? options_.fps : 0;
    session_ = std::move(s);
    first_sequence_.reset();
    return true;
  }

  ReadStatus read(ImageFrame& frame, std::chrono::milliseconds timeout) override {
    if (!session_) return reopen() ? read(frame, timeout) : ReadStatus::NoCamera;
    Session& s = *session_;
    lc::Request* request = nullptr;
    {
      std::unique_lock lock(s.mutex);
      s.completed_cv.wait_for(lock, timeout, [&] { return !s.completed.empty() || s.disconnected; });
      if (s.disconnected) {
        lock.unlock();
        error_ = "libcamera: camera " + info_.identity + " was removed";
        s.stop();
        session_.reset();
        last_reopen_ = Clock::now();
        return ReadStatus::NoCamera;
      }
      if (s.completed.empty()) {
        lock.unlock();
        return onTimeout();
      }
      // Freshest frame: the older completed ones go straight back to the camera.
      request = s.completed.back();
      s.completed.pop_back();
      s.older.assign(s.completed.begin(), s.completed.end());
      s.completed.clear();
      lock.unlock();
      for (lc::Request* r : s.older) s.requeue(r);
    }
    timeouts_ = 0;
    remember(request->metadata());
    lc::FrameBuffer* buffer = request->buffers().begin()->second;
    const lc::FrameMetadata& meta = buffer->metadata();
    if (meta.status != lc::FrameMetadata::FrameSuccess) {
      s.requeue(request);
      error_ = "libcamera: a frame came back with an error";
      return ReadStatus::Timeout;
    }
    if (!first_sequence_) first_sequence_ = meta.sequence;
    Mapping& m = s.mappings.at(buffer);
    const lc::StreamConfiguration& sc = s.config->at(0);
    frame.timestamp_ns = int64_t(meta.timestamp);
    frame.sequence = meta.sequence - *first_sequence_;
    frame.source_index = -1;
    if (conversion_ == PixelFormat::BGR24 && sc.stride % 3 == 0) {
      // No conversion: the frame wraps the mapped buffer and requeues it when released.
      frame.image = cv::Mat(int(sc.size.height), int(sc.size.width), CV_8UC3, const_cast<uint8_t*>(m.data), sc.stride);
      // The deleter holds the session too: the mapping the image points into must outlive it.
      m.device.bytes_used = 0;
      for (const auto& plane : meta.planes()) m.device.bytes_used += plane.bytesused;
      std::shared_ptr<Session> keep = session_;
      {
        std::lock_guard lock(s.mutex);
        s.held[request->cookie()] = 1;
      }
      frame.buffer_owner = std::shared_ptr<const void>(&m.device, [keep, request](const void*) { keep->requeue(request, true); });
      return ReadStatus::Frame;
    }
    if (frame.buffer_owner) {  // do not convert into someone else's device buffer
      frame.buffer_owner.reset();
      frame.image.release();
    }
    const Result<void> converted =
        convertToMat(*conversion_, m.data, m.size, int(sc.size.width), int(sc.size.height), int(sc.stride), frame.image);
    s.requeue(request);
    if (!converted) {
      error_ = "libcamera: " + converted.error();
      return ReadStatus::Error;
    }
    return ReadStatus::Frame;
  }

  ControlState control(CameraControl which) const override {
    ControlState state;
    if (!session_) return state;
    const lc::ControlInfoMap& info = session_->camera->controls();
    const auto has = [&](const lc::ControlId& id) { return info.count(&id) > 0; };
    switch (which) {
      case CameraControl::Exposure:
        state.supported = has(lcc::ExposureTime);
        state.automatic = has(lcc::AeEnable) && ae_enabled_;
        state.value = exposure_us_;
        break;
      case CameraControl::Gain:
        state.supported = has(lcc::AnalogueGain);
        state.automatic = has(lcc::AeEnable) && ae_enabled_;
        state.value = gain_;
        break;
      case CameraControl::WhiteBalance:
        state.supported = has(lcc::ColourGains) || has(lcc::AwbEnable);
        state.automatic = has(lcc::AwbEnable) && awb_enabled_;
        state.value = colour_temperature_;
        break;
      case CameraControl::Focus:
        state.supported = has(lcc::LensPosition);
        state.automatic = has(lcc::AfMode) && af_auto_;
        state.value = lens_position_;
        break;
    }
    return state;
  }

  bool setControl(CameraControl which, double value) override {
    if (!session_) {
      error_ = "libcamera: no camera";
      return false;
    }
    const lc::ControlInfoMap& info = session_->camera->controls();
    const auto has = [&](const lc::ControlId& id) { return info.count(&id) > 0; };
    lc::ControlList changes(info);
    switch (which) {
      case CameraControl::Exposure:
        if (!has(lcc::ExposureTime)) return unsupported(which);
        if (has(lcc::AeEnable)) changes.set(lcc::AeEnable, false), ae_enabled_ = false;
        changes.set(lcc::ExposureTime, int32_t(value));
        break;
      case CameraControl::Gain:
        if (!has(lcc::AnalogueGain)) return unsupported(which);
        if (has(lcc::AeEnable)) changes.set(lcc::AeEnable, false), ae_enabled_ = false;
        changes.set(lcc::AnalogueGain, float(value));
        break;
      case CameraControl::WhiteBalance:
        // 0.0.3 sets manual white balance by colour gains; a colour temperature cannot be set.
        error_ = "libcamera: white balance cannot be set in kelvin through libcamera 0.0.3 (lock it instead)";
        return false;
      case CameraControl::Focus:
        if (!has(lcc::LensPosition)) return unsupported(which);
        if (has(lcc::AfMode)) changes.set(lcc::AfMode, int32_t(lcc::AfModeManual)), af_auto_ = false;
        changes.set(lcc::LensPosition, float(value));
        break;
    }
    apply(changes);
    return true;
  }

  std::vector<std::string> lockControls() override {
    std::vector<std::string> missing;
    if (!session_) return {"exposure", "gain", "white-balance", "focus"};
    const lc::ControlInfoMap& info = session_->camera->controls();
    const auto has = [&](const lc::ControlId& id) { return info.count(&id) > 0; };
    saved_ = Saved{ae_enabled_, awb_enabled_, af_auto_};
    lc::ControlList changes(info);
    if (has(lcc::AeEnable)) changes.set(lcc::AeEnable, false), ae_enabled_ = false;
    if (has(lcc::ExposureTime) && exposure_us_ > 0) changes.set(lcc::ExposureTime, int32_t(exposure_us_));
    if (!has(lcc::ExposureTime)) missing.push_back("exposure");
    if (has(lcc::AnalogueGain) && gain_ > 0) changes.set(lcc::AnalogueGain, float(gain_));
    if (!has(lcc::AnalogueGain)) missing.push_back("gain");
    if (has(lcc::AwbEnable)) {
      changes.set(lcc::AwbEnable, false), awb_enabled_ = false;
      if (has(lcc::ColourGains) && colour_gains_[0] > 0)
        changes.set(lcc::ColourGains, {colour_gains_[0], colour_gains_[1]});
    } else {
      missing.push_back("white-balance");
    }
    if (has(lcc::AfMode) && has(lcc::LensPosition)) {
      changes.set(lcc::AfMode, int32_t(lcc::AfModeManual)), af_auto_ = false;
      changes.set(lcc::LensPosition, float(lens_position_));
    } else if (!has(lcc::LensPosition)) {
      missing.push_back("focus");  // fixed-focus lenses have nothing to lock
    }
    apply(changes);
    return missing;
  }

  void unlockControls() override {
    if (!session_ || !saved_) return;
    const lc::ControlInfoMap& info = session_->camera->controls();
    lc::ControlList changes(info);
    if (info.count(&lcc::AeEnable)) changes.set(lcc::AeEnable, saved_->ae), ae_enabled_ = saved_->ae;
    if (info.count(&lcc::AwbEnable)) changes.set(lcc::AwbEnable, saved_->awb), awb_enabled_ = saved_->awb;
    if (info.count(&lcc::AfMode) && saved_->af)
      changes.set(lcc::AfMode, int32_t(lcc::AfModeContinuous)), af_auto_ = true;
    apply(changes);
    saved_.reset();
  }

 private:
  struct Saved {
    bool ae, awb, af;
  };

  bool unsupported(CameraControl which) {
    error_ = std::string("libcamera: camera ") + info_.identity + " has no " + toString(which) + " control";
    return false;
  }

  void apply(const lc::ControlList& changes) {
    std::lock_guard lock(session_->mutex);
    for (const auto& [id, value] : changes) session_->pending_controls.set(id, value);
  }

  // The values the camera reports, so a lock fixes what auto had settled on.
  void remember(const lc::ControlList& metadata) {
    if (auto v = metadata.get(lcc::ExposureTime)) exposure_us_ = *v;
    if (auto v = metadata.get(lcc::AnalogueGain)) gain_ = *v;
    if (auto v = metadata.get(lcc::ColourTemperature)) colour_temperature_ = *v;
    if (auto v = metadata.get(lcc::ColourGains)) colour_gains_[0] = (*v)[0], colour_gains_[1] = (*v)[1];
    if (auto v = metadata.get(lcc::LensPosition)) lens_position_ = *v;
  }

  bool configure(Session& s) {
    lc::Camera& camera = *s.camera;
    s.config = camera.generateConfiguration({lc::StreamRole::Viewfinder});
    if (!s.config || s.config->empty()) {
      error_ = "libcamera: camera " + camera.id() + " offers no viewfinder stream";
      return false;
    }
    lc::StreamConfiguration& sc = s.config->at(0);
    sc.size = lc::Size(unsigned(options_.width), unsigned(options_.height));
    // The requested format, else BGR (no conversion), else whatever the pipeline proposes.
    std::vector<lc::PixelFormat> wanted;
    if (!options_.pixel_format.empty()) {
      const auto ours = pixelFormatFromName(options_.pixel_format);
      const auto theirs = ours ? libcameraFormat(*ours) : std::nullopt;
      if (!theirs) {
        error_ = "libcamera: pixel format '" + options_.pixel_format + "' is not supported by this backend";
        return false;
      }
      wanted.push_back(*theirs);
    } else {
      wanted = {lc::formats::RGB888, lc::formats::BGR888, lc::formats::YUYV, lc::formats::NV12, lc::formats::UYVY};
    }
    const std::vector<lc::PixelFormat> offered = sc.formats().pixelformats();
    const auto chosen = std::find_if(wanted.begin(), wanted.end(), [&](const lc::PixelFormat& f) {
      return std::find(offered.begin(), offered.end(), f) != offered.end();
    });
    if (chosen != wanted.end()) sc.pixelFormat = *chosen;
    if (s.config->validate() == lc::CameraConfiguration::Invalid) {
      error_ = "libcamera: camera " + camera.id() + " rejects " + sc.toString();
      return false;
    }
    conversion_ = conversionFor(sc.pixelFormat);
    if (!conversion_) {
      error_ = "libcamera: camera " + camera.id() + " delivers " + sc.pixelFormat.toString() +
               ", which this backend does not convert (it takes RGB888, BGR888, YUYV, UYVY, NV12, R8)";
      return false;
    }
    if (!options_.pixel_format.empty() && sc.pixelFormat != *libcameraFormat(*pixelFormatFromName(options_.pixel_format))) {
      error_ = "libcamera: camera " + camera.id() + " does not offer " + options_.pixel_format;
      return false;
    }
    if (const int r = camera.configure(s.config.get()); r != 0) {
      error_ = "libcamera: configuring " + sc.toString() + " failed: " + strerror(-r);
      return false;
    }
    s.stream = sc.stream();
    return true;
  }

  bool allocate(Session& s) {
    s.allocator = std::make_unique<lc::FrameBufferAllocator>(s.camera);
    if (s.allocator->allocate(s.stream) < 0) {
      error_ = "libcamera: cannot allocate buffers";
      return false;
    }
    for (const auto& buffer : s.allocator->buffers(s.stream)) {
      const auto& planes = buffer->planes();
      // All planes are expected in one dmabuf (true of the simple, vimc and uvc pipelines).
      size_t end = 0;
      for (const auto& p : planes) {
        if (p.fd.get() != planes[0].fd.get()) {
          error_ = "libcamera: buffers whose planes live in separate dmabufs are not supported";
          return false;
        }
        end = std::max<size_t>(end, size_t(p.offset) + p.length);
      }
      Mapping m;
      m.length = end;
      m.address = mmap(nullptr, end, PROT_READ, MAP_SHARED, planes[0].fd.get(), 0);
      if (m.address == MAP_FAILED) {
        error_ = "libcamera: cannot map a buffer: " + std::string(strerror(errno));
        return false;
      }
      m.data = static_cast<const uint8_t*>(m.address) + planes[0].offset;
      m.size = end - planes[0].offset;
      const lc::StreamConfiguration& sc = s.config->at(0);
      m.device.dmabuf_fd = planes[0].fd.get();  // owned by the allocator
      m.device.fourcc = fourccOf(*conversion_);
      m.device.width = int(sc.size.width);
      m.device.height = int(sc.size.height);
      m.device.stride = int(sc.stride);
      m.device.data = m.data;
      m.device.index = int(s.requests.size());
      s.mappings[buffer.get()] = m;
      std::unique_ptr<lc::Request> request = s.camera->createRequest(s.requests.size());
      if (!request || request->addBuffer(s.stream, buffer.get()) != 0) {
        error_ = "libcamera: cannot create a request";
        return false;
      }
      s.requests.push_back(std::move(request));
    }
    s.completed.reserve(s.requests.size());
    s.older.reserve(s.requests.size());
    s.held.assign(s.requests.size(), 0);
    return true;
  }

  // A stalled stream is restarted once (stop + start), as a timeout is usually a hiccup.
  ReadStatus onTimeout() {
    if (++timeouts_ >= 2 && session_) {
      timeouts_ = 0;
      session_->stop();
      if (!session_->start(nullptr, error_)) {
        session_.reset();
        return ReadStatus::NoCamera;
      }
    }
    return ReadStatus::Timeout;
  }

  bool reopen() {
    if (Clock::now() - last_reopen_ < std::chrono::seconds(1)) return false;
    last_reopen_ = Clock::now();
    return open();
  }

  std::string requested_id_;
  LiveCameraOptions options_;
  SourceInfo info_;
  std::shared_ptr<Session> session_;
  std::optional<PixelFormat> conversion_;
  std::optional<unsigned> first_sequence_;
  int timeouts_ = 0;
  Clock::time_point last_reopen_{};
  std::string error_;
  // Last values the camera reported, and the auto modes as we last set them.
  double exposure_us_ = 0, gain_ = 0, colour_temperature_ = 0, lens_position_ = 0;
  float colour_gains_[2] = {0, 0};
  bool ae_enabled_ = true, awb_enabled_ = true, af_auto_ = true;
  std::optional<Saved> saved_;
};

}  // namespace

Result<std::unique_ptr<CameraSource>> openLibcameraSource(const std::string& camera_id, const LiveCameraOptions& options) {
  auto source = std::make_unique<LibcameraSource>(camera_id, options);
  if (!source->open()) return Failure{source->lastError()};
  return std::unique_ptr<CameraSource>(std::move(source));
}

Result<std::vector<std::string>> listLibcameraCameras() {
  std::string error;
  auto manager = cameraManager(error);
  if (!manager) return Failure{error};
  std::vector<std::string> ids;
  for (const auto& camera : manager->cameras()) ids.push_back(camera->id());
  return ids;
}

}  // namespace diminish::hal
