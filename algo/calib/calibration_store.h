// Calibrations on disk: one JSON file per camera identity and capture mode under the state
// directory (STATE_DIR/calibrations/<camera>/<mode>.json, docs/calibration.md), written
// atomically, found again by identity and mode, and matched against a model's camera.
#pragma once

#include <filesystem>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "algo/calib/calibration.h"
#include "algo/core/camera_intrinsics.h"
#include "algo/model/textured_model.h"

#include "algo/core/result.h"

namespace diminish::calib {

// Every failure of the store names the file and the problem.
class CalibrationStoreError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// How the camera delivers its images: the resolution, and the sensor crop when the mode takes
// only part of the sensor (a crop changes the field of view, so it is another calibration).
struct CaptureMode {
  int width = 0, height = 0;
  std::optional<cv::Rect> crop;  // in the sensor's full-resolution pixels; none = the whole sensor

  // "640x480", or "1280x720-crop0,120,1920,1080": the file name of the mode's calibration.
  std::string key() const;
  bool operator==(const CaptureMode& other) const;
};

struct StoredCalibration {
  std::string id;               // "<camera key>/<mode key>@<created_utc>": what a model records
  std::string camera_identity;  // the source's identity (SourceInfo::identity) or --camera
  CaptureMode mode;
  CameraIntrinsics intrinsics;  // at mode.width x mode.height
  std::string created_utc;      // ISO 8601, filled by save() when empty
  std::string software_version;
  std::string pattern;          // PatternSpec::describe()
  // The report's figures, so that `diminish model info` and the daemon can say how good it is.
  double rms_px = 0;
  Verdict verdict = Verdict::Redo;
  std::string reason;
  size_t views = 0, points = 0;
  double coverage = 0, tilt_spread_deg = 0;
  double sigma_fx = 0, sigma_fy = 0, sigma_cx = 0, sigma_cy = 0;
  std::vector<std::string> dropped_views;
};

StoredCalibration storedCalibrationFrom(const CalibrationReport& report, const std::string& camera_identity,
                                        const CaptureMode& mode, const std::string& pattern,
                                        const std::string& software_version);

// The file format, both ways (throws CalibrationStoreError naming `what` on a bad document).
std::string calibrationToJson(const StoredCalibration& calibration);
StoredCalibration calibrationFromJson(const std::string& text, const std::string& what);
StoredCalibration readCalibrationFile(const std::filesystem::path& file);

// A file-system-safe, collision-free name for a camera identity: its readable characters and a
// hash of the whole, e.g. "usb-046d_0825_1A2B-video-index0-3f9c2a1e".
std::string cameraKey(const std::string& camera_identity);

class CalibrationStore {
 public:
  explicit CalibrationStore(std::filesystem::path state_dir);
  const std::filesystem::path& stateDir() const { return state_dir_; }
  std::filesystem::path pathFor(const std::string& camera_identity, const CaptureMode& mode) const;

  // Writes (replacing the camera's earlier calibration of that mode) atomically: a temporary
  // file, fsync, rename, fsync of the directory. Fills id and created_utc. Returns the path.
  std::filesystem::path save(StoredCalibration& calibration) const;
  // The calibration of exactly this camera and mode; nullopt when there is none. A file that
  // exists but cannot be read throws (a corrupt calibration must not pass silently).
  std::optional<StoredCalibration> find(const std::string& camera_identity, const CaptureMode& mode) const;
  // Every mode calibrated for this camera.
  std::vector<StoredCalibration> modesOf(const std::string& camera_identity) const;

 private:
  std::filesystem::path state_dir_;
};

// The intrinsics a live source should use, and where they came from.
struct ResolvedIntrinsics {
  CameraIntrinsics intrinsics;
  std::string calibration_id;  // the stored calibration used
  std::string origin;          // for the user: "stored calibration ID" or "... rescaled from 1280x960"
  bool rescaled = false;
};

// The stored calibration of this camera in this mode; else one of its other modes with the same
// aspect ratio and crop, rescaled to this resolution (the largest such mode: scaling down loses
// least). A failure says why there is none and what to do.
Result<ResolvedIntrinsics> findStoredIntrinsics(const CalibrationStore& store, const std::string& camera_identity,
                                                const CaptureMode& mode);

// Whether a model captured with one camera may be used with the live one.
struct ModelCameraCheck {
  bool ok = true;
  bool rescaled = false;  // same camera, other resolution: live intrinsics differ from the model's by a scale
  std::string message;    // why refused, or what was rescaled; empty when the camera and mode match
};
// Refused when the model names another camera, or the same camera in a mode of another aspect
// ratio (another crop); rescaled when only the resolution differs. A model without a camera
// identity or calibration is accepted with a note.
ModelCameraCheck checkModelCamera(const ModelMetadata& model, const std::string& live_identity,
                                  const CameraIntrinsics& live);

}  // namespace diminish::calib
