// An output from a spec string: "null", "file:out.avi" or "file:dir/" (an image sequence),
// "v4l2-out:/dev/videoN[:FORMAT]", "kms" or "kms:card0[:connector[:WxH]]".
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "algo/core/result.h"
#include "hal/output/frame_sink.h"
#include "hal/output/kms/open_kms_sink.h"

namespace diminish::hal {

// What a spec names, before anything is opened.
struct OutputSpec {
  enum class Kind { Null, VideoFile, ImageSequence, V4l2Out, Kms };
  Kind kind = Kind::Null;
  std::string path;          // VideoFile and ImageSequence: the file or folder; V4l2Out: the device
  std::string pixel_format;  // V4l2Out: the format readers get ("BGR24"); empty: YUYV
  KmsSinkOptions kms;
};
// The spec's syntax (a folder is a path ending in / or an existing directory). Refuses what
// openFrameSink would, apart from a device that cannot be opened or a backend not built.
Result<OutputSpec> parseOutputSpec(const std::string& spec);

struct OutputLimits {
  // A file output (video or image folder) stops writing once it has written this many bytes, so
  // that an output left on cannot fill the disk; it then fails every write, saying so. 0: no limit.
  uint64_t max_file_bytes = 0;
};

// A failure that names the problem when the spec is malformed, the device cannot be opened, or
// the build lacks the backend.
Result<std::unique_ptr<FrameSink>> openFrameSink(const std::string& spec, const OutputLimits& limits = {});

}  // namespace diminish::hal
