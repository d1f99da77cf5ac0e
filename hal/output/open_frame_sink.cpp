#include "output/open_frame_sink.h"

#include <filesystem>

#include "diminish/build_config.h"
#include "output/file/file_sinks.h"
#include "output/kms/open_kms_sink.h"
#if DIMINISH_HAVE_V4L2
#include "output/v4l2/v4l2_output_sink.h"
#endif

namespace diminish::hal {

namespace fs = std::filesystem;

std::unique_ptr<FrameSink> openFrameSink(const std::string& spec, std::string& error) {
  error.clear();
  if (spec == "null") return std::make_unique<NullSink>();
  if (spec.starts_with("file:")) {
    const std::string path = spec.substr(5);
    if (path.empty()) {
      error = "file: needs a path: file:out.avi or file:dir/";
      return nullptr;
    }
    std::error_code ec;
    if (path.back() == '/' || fs::is_directory(path, ec)) return ImageSequenceSink::open(path, error);
    const std::string ext = fs::path(path).extension().string();
    if (ext != ".avi" && ext != ".mkv" && ext != ".mp4" && ext != ".mov") {
      error = path + ": a video file ends in .avi, .mkv, .mp4 or .mov; an image sequence folder ends in /";
      return nullptr;
    }
    return std::make_unique<VideoFileSink>(path, 30.0);
  }
  if (spec.starts_with("v4l2-out:")) {
#if DIMINISH_HAVE_V4L2
    V4l2OutputOptions o;
    o.device = spec.substr(9);
    // An optional trailing ":FORMAT" ("v4l2-out:/dev/video10:BGR24").
    if (const size_t colon = o.device.rfind(':'); colon != std::string::npos) {
      const auto format = pixelFormatFromName(o.device.substr(colon + 1));
      if (!format) {
        error = spec + ": unknown pixel format '" + o.device.substr(colon + 1) + "'";
        return nullptr;
      }
      o.format = *format;
      o.device.resize(colon);
    }
    if (o.device.empty()) {
      error = "v4l2-out: needs a device: v4l2-out:/dev/videoN";
      return nullptr;
    }
    return openV4l2OutputSink(o, error);
#else
    error = "V4L2 output not built (configure with DIMINISH_WITH_V4L2=ON)";
    return nullptr;
#endif
  }
  if (spec == "kms" || spec.starts_with("kms:")) {
    KmsSinkOptions options;
    if (!parseKmsSpec(spec, options, error)) return nullptr;
    return openKmsSink(options, error);
  }
  error = "unknown output '" + spec + "': null, file:out.avi, file:dir/, v4l2-out:/dev/videoN, kms[:card[:connector[:WxH]]]";
  return nullptr;
}

}  // namespace diminish::hal
