#include "diminish/run_support.h"

#include <chrono>
#include <filesystem>
#include <sstream>
#include <stdexcept>

#include <opencv2/imgproc.hpp>

#include "diminish/build_config.h"
#include "diminish/commands.h"
#include "model/model_store.h"

namespace diminish::tool {

RenderSettings renderSettingsFrom(const RenderConfig& c) {
  RenderSettings s;
  s.k = c.k;
  s.weights.alpha = static_cast<float>(c.alpha);
  s.weights.beta = static_cast<float>(c.beta);
  s.weights.gamma = static_cast<float>(c.gamma);
  s.weights.v_min = static_cast<float>(c.v_min);
  s.weights.weighting = c.weighting == "paper" ? Weighting::Paper : Weighting::Relative;
  s.blend = c.blend == "fans" ? BlendMode::Fans : BlendMode::SinglePass;
  s.visibility = c.visibility;
  s.visibility_tolerance = static_cast<float>(c.visibility_tolerance);
  s.visibility_downscale = c.visibility_downscale;
  s.texture_budget_bytes = static_cast<size_t>(c.texture_budget_mib) << 20;
  s.texture_downscale = c.texture_downscale;
  s.nearest_texels = c.texture_filter == "nearest";
  s.max_uploads_per_frame = c.max_uploads_per_frame;
  s.readback_downscale = c.readback_downscale;
  s.readback_pbo = c.readback_pbo;
  return s;
}

DiminishOptions diminishOptionsFrom(const Settings& settings) {
  const DiminishConfig& c = settings.diminish;
  DiminishOptions o;
  o.tracking.max_corners = c.max_corners;
  o.tracking.ransac_reprojection_px = c.ransac_px;
  o.tracking.min_inliers = c.min_inliers;
  o.tracking.min_inlier_ratio = c.min_inlier_ratio;
  o.tracking.max_rms_px = c.max_rms_px;
  o.tracking.roi_margin_px = c.roi_margin_px;
  o.tracking.orb_features = c.orb_features;
  o.photometric_registration = c.photometric_registration;
  o.photometric.patch = c.patch_px;
  o.photometric.smoothing = c.ratio_smoothing;
  o.blur_radius = c.blur_radius_px;
  o.tracking_downscale = c.tracking_downscale;
  o.background_photometric = c.background_photometric;
  o.render_downscale = c.render_downscale;
  o.stale_fraction = c.stale_fraction;
  o.stale_frames = c.stale_frames;
  return o;
}

std::unique_ptr<hal::GpuContext> makeGpuContext() {
  hal::GpuContextOptions gpu;
  gpu.platform = hal::gpuPlatformFromName(settings().gpu.platform).value_or(hal::GpuPlatform::Auto);
  gpu.drm_node = settings().gpu.drm_node;
  hal::GpuContext::Created created = hal::GpuContext::create(gpu);
  if (!created.context) throw std::runtime_error("no GPU context: " + created.error);
  return std::move(created.context);
}

void writeWholeModel(const TexturedModel& model, const std::string& path, const std::string& identity) {
  const std::string temporary = path + ".partial";
  {
    ModelMetadata metadata = model.metadata;
    metadata.software_version = DIMINISH_VERSION;
    metadata.camera_identity = identity;
    CreateOptions create;
    create.overwrite = true;
    ModelStore store = ModelStore::create(temporary, metadata, create);
    for (const Keyframe& kf : model.keyframes) store.appendKeyframe(kf);
    store.writeGeometry(model.vertices, model.triangles);
    if (!model.colour_ratios.empty()) store.writeColourRatios(model.colour_ratios);
    if (model.scene_up) store.writeSceneUp(model.scene_up);
    if (!model.rois.empty()) store.writeRois(model.rois);
  }
  std::filesystem::rename(temporary, path);
}

CapturedModel captureFromSource(hal::CameraSource& source, const CameraIntrinsics& intrinsics,
                                const CaptureOptions& options) {
  CaptureSession session(intrinsics, options);
  CapturedModel out;
  ImageFrame frame;
  while (true) {
    const hal::ReadStatus status = source.read(frame, std::chrono::milliseconds(5000));
    if (status == hal::ReadStatus::EndOfStream) break;
    if (status != hal::ReadStatus::Frame) throw std::runtime_error("reading the capture frames: " + source.lastError());
    session.feed(frame);
    ++out.frames;
  }
  if (session.model().keyframes.empty()) {
    const auto& failures = session.bootstrapper().failures();
    throw std::runtime_error("the capture never bootstrapped in " + std::to_string(out.frames) + " frames: " +
                             (failures.empty() ? "the camera did not move enough" : failures.back()));
  }
  const CaptureSummary summary = session.finish();
  out.model = session.model();
  out.model.metadata.scale_convention = "median-depth";
  out.model.metadata.calibration = intrinsics;
  out.trajectory = session.trajectory();
  out.message = summary.message;
  return out;
}

void sideBySide(const std::vector<const cv::Mat*>& panels, const std::vector<std::string>& labels, cv::Mat& out) {
  if (panels.empty()) return;
  const int height = panels.front()->rows;
  int width = 0;
  for (const cv::Mat* p : panels) width += int(std::lround(p->cols * double(height) / p->rows));
  out.create(height, width, CV_8UC3);
  int x = 0;
  cv::Mat scaled, colour;
  for (size_t i = 0; i < panels.size(); ++i) {
    const cv::Mat& p = *panels[i];
    const int w = int(std::lround(p.cols * double(height) / p.rows));
    if (p.channels() == 1)
      cv::cvtColor(p, colour, cv::COLOR_GRAY2BGR);
    else
      colour = p;
    cv::resize(colour, scaled, cv::Size(w, height), 0, 0, cv::INTER_AREA);
    scaled.copyTo(out(cv::Rect(x, 0, w, height)));
    if (i < labels.size()) {
      const double scale = std::max(0.4, height / 600.0);
      cv::putText(out, labels[i], {x + 6, int(18 * scale / 0.5)}, cv::FONT_HERSHEY_SIMPLEX, scale, {0, 0, 0}, 3, cv::LINE_AA);
      cv::putText(out, labels[i], {x + 6, int(18 * scale / 0.5)}, cv::FONT_HERSHEY_SIMPLEX, scale, {255, 255, 255}, 1,
                  cv::LINE_AA);
    }
    x += w;
  }
}

std::vector<double> parseNumbers(const std::string& text, size_t count, const std::string& what) {
  std::vector<double> values;
  std::stringstream in(text);
  std::string item;
  while (std::getline(in, item, ',')) {
    size_t used = 0;
    double v = 0;
    try {
      v = std::stod(item, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used == 0 || used != item.size() || !std::isfinite(v))
      throw std::invalid_argument(what + ": '" + item + "' is not a number");
    values.push_back(v);
  }
  if (values.size() != count)
    throw std::invalid_argument(what + ": expected " + std::to_string(count) + " comma-separated numbers, got '" + text + "'");
  return values;
}

}  // namespace diminish::tool
