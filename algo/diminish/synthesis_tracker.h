// Tracking by synthesis (paper 4.1): the IBR image and depth map drawn at the previous pose are
// the model's projection; Harris corners found in it are tracked into the live frame with LK,
// lifted to 3D through the depth map, and the pose is solved with EPnP + RANSAC and refined on
// the inliers. A quality gate decides whether the pose can be trusted; when it cannot, the
// caller relocalizes (relocalizer.h).
#pragma once

#include <utility>
#include <optional>
#include <vector>

#include <opencv2/core.hpp>

#include "algo/capture/feature_tracking.h"
#include "algo/core/box_filter.h"
#include "algo/core/camera_intrinsics.h"
#include "algo/core/sobel_products.h"
#include "algo/core/square_morphology.h"
#include "algo/core/subpixel_corners.h"
#include "algo/core/pose.h"
#include "algo/core/pnp_ransac.h"
#include "algo/diminish/tracking_options.h"

namespace diminish {

// The 3D-2D registration step shared by tracking and relocalization: EPnP + RANSAC, Levenberg-
// Marquardt refinement on the inliers, every point judged again against the refined pose, and
// the quality gate. Buffers are kept between calls; no heap allocation once they have grown.
class PoseSolver {
 public:
  // Which RANSAC: ours (pnp_ransac.h: no heap allocation, for the frame path), or
  // cv::solvePnPRansac with EPnP, which relocalization keeps: it runs once per loss, and its
  // acceptance figures were measured with it (with ours one dino view at the 1 degree limit of
  // bench reloc's "right" moved from 0.82 to 1.09 degrees).
  enum class Ransac { Ours, OpenCv };
  explicit PoseSolver(Ransac ransac = Ransac::Ours) : ransac_kind_(ransac) {}

  struct Gate {
    double reprojection_px = 3;  // RANSAC inlier distance, and what counts as an inlier after refinement
    int iterations = 100;
    int min_inliers = 30;
    double min_inlier_ratio = 0.5;  // inliers / points given
    double max_rms_px = 2;
  };
  // `image` holds pinhole pixels of the camera `k`. `guess` (may be null) starts RANSAC's final
  // fit and the refinement. Fills ok, pose, inliers, inlier_ratio, rms_px and failure of `result`.
  void solve(const std::vector<cv::Point3f>& object, const std::vector<cv::Point2f>& image, const cv::Matx33d& k,
             const WorldToCamera* guess, const Gate& gate, TrackingResult& result);
  // Per point of the last solve(): 1 when it agrees with the refined pose.
  const std::vector<uchar>& inlierMask() const { return inlier_mask_; }
  // A camera that only turns (a still or pan-tilt camera's model): the centre is fixed in world
  // coordinates and the refinement fits the rotation alone (RANSAC's 6-DoF pose still picks the
  // inliers). nullopt: the general 6-DoF pose.
  void setFixedCentre(std::optional<Eigen::Vector3d> centre) { fixed_centre_ = centre; }
  // With a fixed centre: the refinement fits a zoom too (the focal length, about the principal
  // point), alternating with the rotation; the result's focal_scale is the live focal length over
  // k's. A zoom that moves no image corner by kMinZoomPx is taken as none, so that a fixed lens
  // does not wander with the noise.
  void setFitZoom(bool fit) { fit_zoom_ = fit; }
  static constexpr double kMinZoomPx = 1.0;

 private:
  void setPose(const WorldToCamera& pose);
  // Marks the points within `max_error_px` of their projection at `pose` (inlier_mask_, and
  // copies them to in_object_ / in_image_); returns the sum of their squared errors.
  double judge(const std::vector<cv::Point3f>& object, const std::vector<cv::Point2f>& image, const cv::Matx33d& k,
               const WorldToCamera& pose, double max_error_px);
  // LM on in_object_ / in_image_, judging again after each round, then the gate.
  void refineFrom(const std::vector<cv::Point3f>& object, const std::vector<cv::Point2f>& image, const cv::Matx33d& k,
                  const Gate& gate, TrackingResult& result);

  // The rotation about fixed_centre_ that best turns the world bearings of in_object_ into the
  // camera bearings of in_image_ (Kabsch; no allocation).
  WorldToCamera fitRotationAboutCentre(const cv::Matx33d& k) const;
  // The focal scale of `k` that best maps the points of in_object_, seen at `pose`, onto in_image_
  // (least squares on the offsets from the principal point; no allocation).
  double fitZoom(const cv::Matx33d& k, const WorldToCamera& pose) const;

  Eigen::Vector3d rotation_vector_ = Eigen::Vector3d::Zero(), translation_ = Eigen::Vector3d::Zero();  // the estimate
  std::optional<Eigen::Vector3d> fixed_centre_;
  bool fit_zoom_ = false;
  Ransac ransac_kind_;
  PnpRansac ransac_;
  std::vector<int> ransac_inliers_;
  std::vector<cv::Point3f> in_object_;
  std::vector<cv::Point2f> in_image_;
  std::vector<uchar> inlier_mask_;
};

// Harris corners as goodFeaturesToTrack(useHarrisDetector) finds them (3x3 Sobel, 3x3 window,
// k = 0.04, a quality level relative to the strongest, 3x3 non-maximum suppression, a minimum
// distance, strongest first), but on buffers kept between calls: goodFeaturesToTrack allocates
// several whole-image float buffers per call, and once glibc hands them back to the OS every call
// pays page faults for them again (2.2 -> 7-8 ms per frame measured here at 384x288).
class HarrisCorners {
 public:
  // Replaces `corners` with at most `max_corners`, where `mask` (CV_8U, may be empty) is non-zero.
  void detect(const cv::Mat& grey, const cv::Mat& mask, int max_corners, double quality, double min_distance,
              std::vector<cv::Point2f>& corners);

 private:
  SobelProducts sobel_;
  cv::Mat dxx_, dxy_, dyy_, sxx_, sxy_, syy_, response_, occupied_;
  BoxFilter box_;
  std::vector<std::pair<float, int>> candidates_;  // response, pixel index
  std::vector<cv::Point> blocked_;                 // offsets closer than the minimum distance
  double blocked_for_ = -1;                        // the distance blocked_ was made for
};

class SynthesisTracker {
 public:
  explicit SynthesisTracker(const TrackingOptions& options);

  // Tracking by synthesis: Harris corners in the previous frame's IBR image (ibr_colour CV_8UC4
  // BGRA, alpha 255 where covered; ibr_depth CV_32F camera z, 0 = none; both drawn at
  // previous_pose through the pinhole ibr_view), only where depth is valid and `exclude` (CV_8U,
  // ibr size, non-zero = the ROI at the previous pose; may be empty) is zero (dilated by
  // roi_margin_px); LK into live_grey (undistorted grey current frame seen through the pinhole
  // live_view; live may be larger than the IBR by an integer factor: then it is tracked at the
  // IBR's scale on a resized copy), 3D from the depth map, EPnP + RANSAC, LM refinement on the
  // inliers, quality gate. No allocation of its own per frame once sizes settle.
  //
  // With constant_velocity the new pose (and where LK starts) is predicted from the last
  // frame-to-frame motion: when previous_pose is the pose this tracker returned last, and the
  // call before was such a continuation too (so that the motion is between two tracked frames,
  // not the correction of an external pose such as a relocalization refined on its own frame).
  // Otherwise it starts from previous_pose.
  TrackingResult track(const cv::Mat& ibr_colour, const cv::Mat& ibr_depth, const CameraIntrinsics& ibr_view,
                       const WorldToCamera& previous_pose, const cv::Mat& exclude, const cv::Mat& live_grey,
                       const CameraIntrinsics& live_view);

  // track() in two steps. The first needs only the reference (the IBR image, its depth and the
  // ROI mask at previous_pose: the corners, lifted to 3D, and the IBR's pyramid), so that a caller
  // can run it on another thread while the frame the IBR was drawn for is still being composited;
  // the second tracks one live frame from it. The images given to prepareReference may be
  // released or reused once it returns. One trackPrepared per prepareReference: a second call
  // without a new reference fails ("no reference prepared").
  void prepareReference(const cv::Mat& ibr_colour, const cv::Mat& ibr_depth, const CameraIntrinsics& ibr_view,
                        const WorldToCamera& previous_pose, const cv::Mat& exclude);
  TrackingResult trackPrepared(const cv::Mat& live_grey, const CameraIntrinsics& live_view);

  // A reference of given points instead of the IBR's corners, for a model whose drawing covers
  // too little of the frame to give corners (KITTI-07's street: a tenth of it) while the last
  // pose came with matches spread over the frame (a relocalization's). `grey` (CV_8UC1) is the
  // frame the points were seen in, at `size` times an integer; per point, its pixel at `size`'s
  // scale and its world position; `pose` is the frame's. Then trackPrepared() as after
  // prepareReference().
  void prepareFromPoints(const cv::Mat& grey, cv::Size size, const WorldToCamera& pose,
                         const std::vector<cv::Point2f>& pixels, const std::vector<cv::Point3f>& points);
  // The reference of the last prepareFromPoints() again, for one more frame, predicted from
  // `pose` (the last frame's): the points are tracked from the frame they were seen in, not
  // chained frame to frame, so LK's drift does not add up. False when there is none.
  bool rearm(const WorldToCamera& pose);

  // Forgets the motion used for prediction.
  void reset() { have_last_ = false; }
  // See PoseSolver::setFixedCentre.
  void setFixedCentre(std::optional<Eigen::Vector3d> centre) { solver_.setFixedCentre(centre); }
  // See PoseSolver::setFitZoom.
  void setFitZoom(bool fit) { solver_.setFitZoom(fit); }
  // The pose the last call started from (previous_pose, or its constant-velocity prediction).
  const WorldToCamera& lastPrediction() const { return predicted_; }
  const TrackingOptions& options() const { return options_; }
  // The last call's corners in the IBR image and where they were tracked to (IBR scale), for
  // displays and tests.
  const std::vector<cv::Point2f>& corners() const { return corners_; }
  const std::vector<cv::Point2f>& trackedPixels() const { return tracked_; }

  // Where the last call's time went (wall clock, ms).
  struct StageTimes {
    double prepare_ms = 0;  // grey conversion, shrinking the live frame, the corner mask
    double corners_ms = 0;  // Harris + sub-pixel + lifting to 3D, the IBR's pyramid
    double lk_ms = 0;       // the live frame's pyramid, forward and backward LK
    double pose_ms = 0;     // EPnP + RANSAC, refinement, gate
    double reference_ms = 0;  // prepareReference in all
    double live_ms = 0;       // trackPrepared in all
  };
  const StageTimes& lastTimes() const { return times_; }

 private:
  void buildCornerMask(const cv::Mat& ibr_colour, const cv::Mat& ibr_depth, const cv::Mat& exclude);

  TrackingOptions options_;
  CaptureOptions lk_options_;  // the LK settings in the form the capture's tracker takes
  LkTracker lk_;
  PoseSolver solver_;
  HarrisCorners harris_;
  SubPixelCorners subpixel_;
  // "This close" in the chessboard metric: square windows (a disc of radius 12 cost several times
  // more per frame), on kept buffers (OpenCV's erode and dilate allocate every call).
  int coverage_radius_ = 0, roi_radius_ = 0;
  SquareMorphology morphology_;

  cv::Mat ibr_grey_, live_small_, alpha_, valid_depth_, mask_, corner_mask_, exclude_dilated_;
  LkPyramid ibr_pyramid_, live_pyramid_;
  std::vector<cv::Point2f> corners_, tracked_, image_points_;
  std::vector<cv::Point3f> lifted_, object_points_;
  std::vector<uchar> ok_;
  StageTimes times_, reference_times_;
  // What prepareReference left for trackPrepared.
  struct Reference {
    bool ready = false;
    const char* failure = nullptr;  // why no frame can be tracked from it
    int corners = 0;
    cv::Size size;
    WorldToCamera pose;
  } reference_;

  // For the constant-velocity prediction: the last successful call's previous pose and result,
  // and whether that call itself continued the one before.
  bool have_last_ = false, last_continued_ = false;
  WorldToCamera last_previous_, last_result_, predicted_;
};

}  // namespace diminish
