#include "hal/camera/camera_source.h"

namespace diminish::hal {

const char* toString(ReadStatus status) {
  switch (status) {
    case ReadStatus::Frame: return "frame";
    case ReadStatus::EndOfStream: return "end-of-stream";
    case ReadStatus::Timeout: return "timeout";
    case ReadStatus::Skipped: return "skipped";
    case ReadStatus::NoCamera: return "no-camera";
    case ReadStatus::Error: return "error";
  }
  return "unknown";
}

const char* toString(CameraControl control) {
  switch (control) {
    case CameraControl::Exposure: return "exposure";
    case CameraControl::Gain: return "gain";
    case CameraControl::WhiteBalance: return "white-balance";
    case CameraControl::Focus: return "focus";
  }
  return "unknown";
}

}  // namespace diminish::hal
