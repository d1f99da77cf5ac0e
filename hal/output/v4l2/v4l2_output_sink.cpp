#include "hal/output/v4l2/v4l2_output_sink.h"

#include <fcntl.h>
#include <linux/videodev2.h>
#include <sys/ioctl.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <vector>

#include "hal/common/ioctl.h"

namespace diminish::hal {

namespace {

// Opens `path` and checks it takes output frames through write(): the fd, or why not.
Result<int> openOutputDevice(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDWR | O_CLOEXEC);
  if (fd < 0) return Failure{path + ": " + std::strerror(errno)};
  v4l2_capability cap{};
  if (xioctl(fd, VIDIOC_QUERYCAP, &cap) < 0) {
    Failure failure{path + ": not a V4L2 device (" + std::strerror(errno) + ")"};
    close(fd);
    return failure;
  }
  const uint32_t caps = (cap.capabilities & V4L2_CAP_DEVICE_CAPS) ? cap.device_caps : cap.capabilities;
  // v4l2loopback with exclusive_caps=1 shows OUTPUT only while no writer streams, which is now.
  if (!(caps & V4L2_CAP_VIDEO_OUTPUT)) {
    close(fd);
    return Failure{path + " (" + reinterpret_cast<const char*>(cap.card) + ") is not a video output device"};
  }
  if (!(caps & V4L2_CAP_READWRITE)) {
    close(fd);
    return Failure{path + " (" + reinterpret_cast<const char*>(cap.card) +
                   ") does not accept write(); only write()-capable output devices (v4l2loopback) are supported"};
  }
  return fd;
}

class V4l2OutputSink final : public FrameSink {
 public:
  V4l2OutputSink(V4l2OutputOptions options, int fd) : options_(std::move(options)), fd_(fd) {}
  ~V4l2OutputSink() override {
    if (fd_ >= 0) close(fd_);
  }

  Result<void> write(const ImageFrame& frame) override {
    if (fd_ < 0) {  // lost earlier: try the device again
      Result<int> reopened = openOutputDevice(options_.device);
      if (!reopened) return Failure{reopened.error()};
      fd_ = *reopened;
      configured_ = false;
    }
    const cv::Mat& image = frame.image;
    if (!configured_) {
      Result<void> configured = configure(image.cols, image.rows);
      if (!configured) return configured;
    }
    if (image.cols != width_ || image.rows != height_)
      return Failure{"frame size " + std::to_string(image.cols) + "x" + std::to_string(image.rows) +
                     " differs from the " + std::to_string(width_) + "x" + std::to_string(height_) +
                     " the device was set to"};
    if (Result<void> converted = convertFromMat(image, options_.format, bytes_); !converted) return converted;
    const ssize_t n = ::write(fd_, bytes_.data(), bytes_.size());
    if (n != ssize_t(bytes_.size())) {
      const int e = errno;
      Failure failure{options_.device + ": write: " + (n < 0 ? std::strerror(e) : "short write")};
      if (n < 0 && (e == ENODEV || e == ENXIO)) {
        close(fd_);
        fd_ = -1;
      }
      return failure;
    }
    return {};
  }

  std::string describe() const override {
    return "v4l2-out:" + options_.device + " " + toString(options_.format) +
           (configured_ ? " " + std::to_string(width_) + "x" + std::to_string(height_) : std::string());
  }

 private:
  Result<void> configure(int width, int height) {
    if (width <= 0 || height <= 0) return Failure{"empty frame"};
    v4l2_format fmt{};
    fmt.type = V4L2_BUF_TYPE_VIDEO_OUTPUT;
    fmt.fmt.pix.width = uint32_t(width);
    fmt.fmt.pix.height = uint32_t(height);
    fmt.fmt.pix.pixelformat = fourccOf(options_.format);
    fmt.fmt.pix.field = V4L2_FIELD_NONE;
    fmt.fmt.pix.bytesperline = uint32_t(minimalStride(options_.format, width));
    fmt.fmt.pix.sizeimage = uint32_t(imageBytes(options_.format, width, height, minimalStride(options_.format, width)));
    fmt.fmt.pix.colorspace = V4L2_COLORSPACE_SRGB;
    if (xioctl(fd_, VIDIOC_S_FMT, &fmt) < 0)
      return Failure{options_.device + ": VIDIOC_S_FMT " + toString(options_.format) + ": " + std::strerror(errno)};
    if (fmt.fmt.pix.pixelformat != fourccOf(options_.format) || int(fmt.fmt.pix.width) != width ||
        int(fmt.fmt.pix.height) != height)
      return Failure{options_.device + " refused " + toString(options_.format) + " " + std::to_string(width) + "x" +
                     std::to_string(height) + " (it offered " + fourccToString(fmt.fmt.pix.pixelformat) + " " +
                     std::to_string(fmt.fmt.pix.width) + "x" + std::to_string(fmt.fmt.pix.height) + ")"};
    if (options_.fps > 0) {
      v4l2_streamparm parm{};
      parm.type = V4L2_BUF_TYPE_VIDEO_OUTPUT;
      parm.parm.output.timeperframe = {1000, uint32_t(std::lround(options_.fps * 1000))};
      xioctl(fd_, VIDIOC_S_PARM, &parm);  // best effort: only announces the rate
    }
    width_ = width;
    height_ = height;
    configured_ = true;
    return {};
  }

  V4l2OutputOptions options_;
  int fd_ = -1;
  bool configured_ = false;
  int width_ = 0, height_ = 0;
  std::vector<uint8_t> bytes_;
};

}  // namespace

Result<std::unique_ptr<FrameSink>> openV4l2OutputSink(const V4l2OutputOptions& options) {
  if (options.format == PixelFormat::MJPEG)
    return Failure{"MJPEG is not an output format (YUYV, UYVY, NV12, GREY, RGB24, BGR24)"};
  Result<int> fd = openOutputDevice(options.device);
  if (!fd) return Failure{fd.error()};
  return std::unique_ptr<FrameSink>(std::make_unique<V4l2OutputSink>(options, *fd));
}

}  // namespace diminish::hal
