// Readers for the recorded-sequence formats diminish replays (docs/datasets.md describes each).
// Every reader checks what it reads (counts, numbers, rigid rotations, that images exist) and
// returns a Failure whose message names the file, the line where it can, and the problem.
// Poses come out as WorldToCamera in OpenCV camera axes; intrinsics in OpenCV's pixel convention
// (integer coordinates at pixel centres).
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <opencv2/core.hpp>

#include "algo/core/result.h"
#include "hal/camera/datasets/dataset.h"

namespace diminish::hal {

// ---- Plain image folders -------------------------------------------------------------------

// "img2.png" < "img10.png": digit runs compare as numbers, the rest character by character.
bool naturalLess(std::string_view a, std::string_view b);
// True for the image files replay reads: png, jpg, jpeg, pgm, ppm, bmp, tif, tiff (any case).
bool hasImageExtension(const std::filesystem::path& file);
// The image files directly in `dir`, in natural order of their file names. Fails when there are none.
Result<std::vector<std::filesystem::path>> listImageFiles(const std::filesystem::path& dir);
// True when `bytes` begin like one of the formats replay reads (PNG, JPEG, PNM P1-P6, BMP, TIFF).
// Checked before a decoder sees a recorded file: OpenCV's imdecode/imread hand the bytes to
// whichever of its decoders claims them, whatever the file's name, and one of those (gdcm, for a
// DICOM signature) abort()s the process on a malformed stream.
bool hasReplayImageSignature(const uint8_t* bytes, size_t size);
// Width and height of an image file (decodes it once; a file that is no replay image is refused).
Result<cv::Size> probeImageSize(const std::filesystem::path& image);
// A folder of images without timestamps or poses; `intrinsics` (if any) apply to every view.
Result<Dataset> readImageDirectory(const std::filesystem::path& dir,
                                   std::optional<CameraIntrinsics> intrinsics = std::nullopt);
// The shared-data intrinsics file: one line `fx fy cx cy [k1 [k2 p1 p2 [k3 [k4 k5 k6]]]]`
// (OpenCV distortion order), lines starting with '#' are comments. The file holds no image
// size: `image_size` gives it (an empty size leaves width and height 0, for the caller to fill
// in). Numbers are taken as they are (OpenCV pixel convention).
Result<CameraIntrinsics> readIntrinsicsText(const std::filesystem::path& file, cv::Size image_size);

// ---- Middlebury multi-view stereo ----------------------------------------------------------

// `*_par.txt` (or the folder holding exactly one): a count line, then
// `name k11..k33 r11..r33 t1 t2 t3` per image, P = K [R | t] with [R | t] world-to-camera.
Result<Dataset> readMiddlebury(const std::filesystem::path& par_file_or_dir);

// ---- NeRF / instant-ngp / nerfstudio transforms.json ---------------------------------------

// transforms.json (or a folder holding transforms.json, else transforms_train.json).
// transform_matrix is camera-to-world with OpenGL camera axes (y up, z backward); intrinsics
// from fl_x/fl_y/cx/cy/k1/k2/k3/p1/p2/w/h (file level, overridden per frame) or camera_angle_x.
Result<Dataset> readNerf(const std::filesystem::path& transforms_or_dir);

// ---- COLMAP text models --------------------------------------------------------------------

struct ColmapOptions {
  // Folder the NAMEs in images.txt are relative to. Empty: the first of <model>/images,
  // <model>/../images, <model>/.., its subfolders, the same one level further up, and <model>
  // itself, that holds every image.
  std::filesystem::path image_root;
};
// A folder with cameras.txt and images.txt. Views are sorted by NAME (natural order).
Result<Dataset> readColmapText(const std::filesystem::path& model_dir, const ColmapOptions& options = {});

// ---- TUM RGB-D and TUM-format trajectories -------------------------------------------------

// One line of a TUM-format trajectory: `stamp tx ty tz qx qy qz qw`, camera-to-world (t is the
// camera centre, q the Hamilton quaternion of the rotation). The stamp is a time in seconds in
// TUM's groundtruth.txt and a frame index in the shared data's colmap/reference-poses.txt.
struct TrajectoryPose {
  double stamp = 0;
  CameraToWorld camera_to_world;
};
Result<std::vector<TrajectoryPose>> readTrajectory(const std::filesystem::path& file);

struct TumOptions {
  // The files hold no calibration: give it here (see tumFreiburgIntrinsics); a zero width or
  // height is filled from the first image.
  std::optional<CameraIntrinsics> intrinsics;
  // A view gets the ground-truth pose nearest in time when it is at most this far (TUM's
  // associate.py default).
  double max_time_difference_s = 0.02;
};
// A TUM RGB-D sequence folder: rgb.txt (`timestamp filename`) and, when present, groundtruth.txt.
Result<Dataset> readTum(const std::filesystem::path& dir, const TumOptions& options = {});
// The colour-camera calibration TUM publishes for its Kinects: "fr1", "fr2" or "fr3" (640x480).
Result<CameraIntrinsics> tumFreiburgIntrinsics(std::string_view camera);

// ---- ViSP camera XML -----------------------------------------------------------------------

struct VispCameraSelection {
  std::string camera_name;       // <name> to pick; empty: any (it must then be unambiguous)
  bool with_distortion = false;  // perspectiveProjWithDistortion (kud) instead of without
};
// The <camera> of a ViSP XML file (vpXmlParserCamera files and the <conf> files of ViSP's
// model-based tracker). When `image_size` is given, cameras calibrated for another size are
// skipped; the result's size is the file's, else `image_size`.
Result<CameraIntrinsics> readVispCameraXml(const std::filesystem::path& xml, const VispCameraSelection& selection,
                                           cv::Size image_size = {});
// An image folder calibrated by a ViSP XML file.
Result<Dataset> readVispSequence(const std::filesystem::path& image_dir, const std::filesystem::path& xml,
                                 const VispCameraSelection& selection = {});

}  // namespace diminish::hal
