#include "hal/output/open_frame_sink.h"

#include <filesystem>

#include "generated/build_config.h"
#include "hal/common/pixel_conversion.h"
#include "hal/output/file/file_sinks.h"
#if DIMINISH_HAVE_V4L2
#include "hal/output/v4l2/v4l2_output_sink.h"
#endif

namespace diminish::hal {

namespace fs = std::filesystem;

Result<OutputSpec> parseOutputSpec(const std::string& spec) {
  OutputSpec out;
  if (spec == "null") return out;
  if (spec.starts_with("file:")) {
    out.path = spec.substr(5);
    if (out.path.empty()) return Failure{"file: needs a path: file:out.avi or file:dir/"};
    std::error_code ec;
    if (out.path.back() == '/' || fs::is_directory(out.path, ec)) {
      out.kind = OutputSpec::Kind::ImageSequence;
      return out;
    }
    const std::string ext = fs::path(out.path).extension().string();
    if (ext != ".avi" && ext != ".mkv" && ext != ".mp4" && ext != ".mov")
      return Failure{out.path + ": a video file ends in .avi, .mkv, .mp4 or .mov; an image sequence folder ends in /"};
    out.kind = OutputSpec::Kind::VideoFile;
    return out;
  }
  if (spec.starts_with("v4l2-out:")) {
    out.kind = OutputSpec::Kind::V4l2Out;
    out.path = spec.substr(9);
    // An optional trailing ":FORMAT" ("v4l2-out:/dev/video10:BGR24").
    if (const size_t colon = out.path.rfind(':'); colon != std::string::npos) {
      out.pixel_format = out.path.substr(colon + 1);
      out.path.resize(colon);
      if (!pixelFormatFromName(out.pixel_format)) return Failure{spec + ": unknown pixel format '" + out.pixel_format + "'"};
    }
    if (out.path.empty()) return Failure{"v4l2-out: needs a device: v4l2-out:/dev/videoN"};
    return out;
  }
  if (spec == "kms" || spec.starts_with("kms:")) {
    out.kind = OutputSpec::Kind::Kms;
    Result<KmsSinkOptions> kms = parseKmsSpec(spec);
    if (!kms) return Failure{kms.error()};
    out.kms = *kms;
    return out;
  }
  return Failure{"unknown output '" + spec + "': null, file:out.avi, file:dir/, v4l2-out:/dev/videoN, kms[:card[:connector[:WxH]]]"};
}

Result<std::unique_ptr<FrameSink>> openFrameSink(const std::string& spec, const OutputLimits& limits) {
  Result<OutputSpec> parsed = parseOutputSpec(spec);
  if (!parsed) return Failure{parsed.error()};
  const OutputSpec& o = *parsed;
  switch (o.kind) {
    case OutputSpec::Kind::Null: return std::unique_ptr<FrameSink>(std::make_unique<NullSink>());
    case OutputSpec::Kind::ImageSequence: {
      auto sink = ImageSequenceSink::open(o.path, "png", limits.max_file_bytes);
      if (!sink) return Failure{sink.error()};
      return std::unique_ptr<FrameSink>(std::move(*sink));
    }
    case OutputSpec::Kind::VideoFile:
      return std::unique_ptr<FrameSink>(std::make_unique<VideoFileSink>(o.path, 30.0, limits.max_file_bytes));
    case OutputSpec::Kind::V4l2Out: {
#if DIMINISH_HAVE_V4L2
      V4l2OutputOptions v4l2;
      v4l2.device = o.path;
      if (!o.pixel_format.empty()) v4l2.format = *pixelFormatFromName(o.pixel_format);
      return openV4l2OutputSink(v4l2);
#else
      return Failure{"V4L2 output not built (configure with DIMINISH_WITH_V4L2=ON)"};
#endif
    }
    case OutputSpec::Kind::Kms: return openKmsSink(o.kms);
  }
  return Failure{"unknown output '" + spec + "'"};
}

}  // namespace diminish::hal
