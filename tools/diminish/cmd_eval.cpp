// diminish eval: the diminished-reality quality benchmark (docs/diminish.md, "Quality").
//
// There is no real object-present / object-absent pair, so for each real sequence:
//  - pre-observe on one part (the live capture on video, the offline build on posed stills) and
//    hold out a contiguous block of frames;
//  - paste a textured 3D box, standing at a fixed place in the scene, into the held-out frames
//    with poses from an independent source (COLMAP reference trajectories, Middlebury's
//    calibration), never with the system's estimate: the reference frame is mapped into the
//    model's by a similarity fitted on the capture frames only;
//  - optionally light the held-out frames differently (simulated, and reported as such): a
//    per-channel gain ramp and a moving point light whose effect follows the scene's geometry;
//  - run the pipeline on the occluded frames with tracking on, and score PSNR and SSIM inside the
//    box's mask and its bounding box against the untouched frames; beside it, on the same frames
//    and masks: OpenCV inpainting (Telea, Navier-Stokes), the nearest single keyframe, and the
//    pipeline without photometric registration.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <optional>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "algo/capture/offline_build.h"
#include "algo/diminish/compositor.h"
#include "algo/diminish/mesh_depth.h"
#include "algo/eval/box_placement.h"
#include "algo/eval/dr_metrics.h"
#include "algo/eval/lighting.h"
#include "algo/eval/occluder.h"
#include "algo/eval/trajectory.h"
#include "algo/render/ibr_renderer.h"
#include "generated/build_config.h"
#include "hal/camera/datasets/readers.h"
#include "hal/camera/replay/open_replay_source.h"
#include "tools/diminish/commands.h"
#include "tools/diminish/run_support.h"

namespace diminish::tool {

namespace {

namespace fs = std::filesystem;
using nlohmann::json;

struct SequenceSpec {
  std::string name;
  std::string source;            // openDataset spec
  fs::path intrinsics;           // for image folders
  fs::path reference;            // reference-poses.txt (video); empty: the dataset's ground truth
  fs::path points;               // COLMAP points3D.txt (where to stand the box); empty: model vertices
  bool posed_stills = false;     // offline build from the ground-truth poses
  int64_t capture_begin = 0, capture_end = 0;  // [begin, end) pre-observed (video)
  int64_t held_begin = 0, held_end = 0;        // [begin, end) held out: wholly before or after the capture
  double box_width = 0.2;        // of the image width, at the middle held-out frame
};

std::vector<SequenceSpec> builtInSequences(const fs::path& data, const fs::path& visp) {
  std::vector<SequenceSpec> s;
  // ViSP cube: the camera moves in frames 17-68; the capture ends inside that motion.
  s.push_back({"cube", (visp / "cube").string(), data / "visp-cube-moving/intrinsics.txt",
               data / "visp-cube-moving/colmap/reference-poses.txt", data / "visp-cube-moving/colmap/points3D.txt", false, 0,
               56, 56, 80, 0.18});
  // KITTI-07: driving forward down a straight street (frames 45-115). The held-out block comes
  // before the capture: a capture that precedes it saw what lies ahead of the held-out views only
  // from farther away, near the focus of expansion where nothing triangulates, and its mesh
  // covered no box position there (best 13% of the box's pixels after capturing 0-99, holding out
  // 100-111). Capturing 60-159 after holding out 48-59 drives up to what the held-out views see
  // ahead. The box is 0.06 of the 1226-pixel width, about a fifth of the image height as on the
  // other sequences (0.12 would be half the height; the model covers no place for it either way).
  s.push_back({"kitti07", (data / "kitti07/image_0").string(), "", data / "kitti07/colmap/reference-poses.txt",
               data / "kitti07/colmap/points3D.txt", false, 60, 160, 48, 60, 0.06});
  // Middlebury stills: a contiguous arc of the ring is held out, the rest built offline.
  s.push_back({"templeRing", "middlebury:" + (data / "templeRing").string(), "", "", "", true, 0, 0, 20, 25, 0.18});
  s.push_back({"dino", "middlebury:" + (data / "dino").string(), "", "", "", true, 0, 0, 20, 25, 0.18});
  return s;
}

constexpr int64_t kFrameIntervalNs = 33'333'333;  // the capture is fed 30 Hz timestamps

struct Frame {
  cv::Mat image;  // as recorded (grey or BGR), possibly downscaled
  std::optional<WorldToCamera> reference;  // in the reference frame
};

struct Loaded {
  std::vector<Frame> frames;
  CameraIntrinsics camera;  // with distortion, after downscaling
};

cv::Mat readImage(const fs::path& path) {
  cv::Mat image = cv::imread(path.string(), cv::IMREAD_UNCHANGED);
  if (image.empty()) throw std::runtime_error("cannot read " + path.string());
  if (image.depth() != CV_8U) image.convertTo(image, CV_8U, image.depth() == CV_16U ? 1.0 / 257 : 1.0);
  if (image.channels() == 4) cv::cvtColor(image, image, cv::COLOR_BGRA2BGR);
  return image;
}

Loaded load(const SequenceSpec& spec, int max_width) {
  hal::ReplaySourceOptions options;
  options.intrinsics_file = spec.intrinsics;
  if (spec.name == "kitti07")  // KITTI's rectified P0 (calib.txt)
    options.intrinsics = CameraIntrinsics::pinhole(1226, 370, 707.0912, 707.0912, 601.8873, 183.1104);
  auto dataset = hal::openDataset(spec.source, options);
  if (!dataset) throw std::runtime_error(dataset.error());
  Loaded out;
  std::map<int64_t, WorldToCamera> reference;
  if (!spec.reference.empty()) {
    auto poses = hal::readTrajectory(spec.reference);
    if (!poses) throw std::runtime_error(poses.error());
    for (const auto& p : *poses) reference[int64_t(std::llround(p.stamp))] = p.camera_to_world.inverse();
  }
  const CameraIntrinsics* k = dataset->intrinsicsOf(0);
  if (!k) throw std::runtime_error(spec.name + ": no intrinsics");
  out.camera = *k;
  double scale = 1;
  if (max_width > 0 && out.camera.width > max_width) {
    scale = double(max_width) / out.camera.width;
    out.camera = out.camera.resized(max_width, int(std::lround(out.camera.height * scale)));
  }
  for (size_t i = 0; i < dataset->views.size(); ++i) {
    const hal::DatasetView& v = dataset->views[i];
    Frame f;
    f.image = readImage(v.image_path);
    if (scale != 1) cv::resize(f.image, f.image, {out.camera.width, out.camera.height}, 0, 0, cv::INTER_AREA);
    if (spec.reference.empty())
      f.reference = v.ground_truth;
    else if (auto it = reference.find(int64_t(i)); it != reference.end())
      f.reference = it->second;
    if (const CameraIntrinsics* own = dataset->intrinsicsOf(i); own && !(*own == *k))
      throw std::runtime_error(spec.name + ": views with different intrinsics are not supported by eval");
    out.frames.push_back(std::move(f));
  }
  return out;
}

// x_model = s R x_ref + t: the reference pose of a frame expressed in the model's frame and units.
WorldToCamera toModel(const WorldToCamera& ref, const eval::Similarity& s) {
  WorldToCamera m;
  m.rotation = ref.rotation * s.rotation.transpose();
  m.translation = s.scale * ref.translation - m.rotation * s.translation;
  return m;
}

std::vector<Eigen::Vector3d> readColmapPoints(const fs::path& file) {
  std::ifstream in(file);
  if (!in) throw std::runtime_error("cannot read " + file.string());
  std::vector<Eigen::Vector3d> points;
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream fields(line);
    long id;
    double x, y, z;
    if (fields >> id >> x >> y >> z) points.emplace_back(x, y, z);
  }
  return points;
}

struct Prepared {
  std::string name;
  std::shared_ptr<const TexturedModel> model;  // shared with the pipelines
  CameraIntrinsics camera;
  std::vector<int64_t> held;                 // indices of the held-out frames
  std::vector<WorldToCamera> held_poses;     // reference poses in the model frame
  eval::BoxOccluder box;                     // model frame
  std::string model_note;
};

// Where the box stands (eval/box_placement.h): its choice logged, its failure named by sequence.
eval::BoxOccluder placeBox(const std::vector<Eigen::Vector3d>& points, const Prepared& p, double width_fraction) {
  const auto note = [&](const std::string& text) { std::fprintf(stderr, "eval: %s: %s\n", p.name.c_str(), text.c_str()); };
  try {
    return eval::placeHeldOutBox(points, *p.model, p.camera.withoutDistortion(), p.held_poses, width_fraction, note);
  } catch (const std::runtime_error& e) {
    throw std::runtime_error(p.name + ": " + e.what());
  }
}

// Middlebury's gantry had two configurations; in the second the cameras are rolled half a turn
// (the set's README: such images "may appear to be upside-down", the calibration accounting for
// it). In the shared templeRing the photographs of the second configuration (views 32-47) are
// turned by 180 degrees against their calibration (docs/datasets.md, docs/rendering.md), and a
// model built from them holds a mirrored structure: it drew relocalization and tracking 6 degrees
// off on held-out views next to good keyframes. As the renderer's real-data test does, a model of
// the first configuration's views (none of the held-out block) is rendered at each view of the
// second, and the photograph is turned when it fits turned. Changes nothing when they fit as they are.
void orientSecondConfiguration(const SequenceSpec& spec, Loaded& loaded, const Settings& config) {
  const auto held = [&](size_t i) { return int64_t(i) >= spec.held_begin && int64_t(i) < spec.held_end; };
  if (loaded.frames.empty() || !loaded.frames.front().reference) return;
  const Eigen::Vector3d first_x = loaded.frames.front().reference->rotation.row(0).transpose();
  const auto second = [&](const Frame& f) { return f.reference && f.reference->rotation.row(0).dot(first_x) < 0; };
  std::vector<PosedImage> reference;
  bool any_second = false;
  for (size_t i = 0; i < loaded.frames.size(); ++i) {
    const Frame& f = loaded.frames[i];
    any_second = any_second || second(f);
    if (f.reference && !second(f) && !held(i)) reference.push_back({f.image, loaded.camera, *f.reference, 0, std::to_string(i)});
  }
  if (!any_second || loaded.frames.front().image.channels() != 3) return;
  const OfflineResult built = buildFromPosedImages(reference, config.capture);
  if (!built.message.empty()) throw std::runtime_error(spec.name + ": the orientation check's model failed: " + built.message);
  IbrRenderer renderer;
  renderer.setModel(built.model);
  const CameraIntrinsics view = loaded.camera.withoutDistortion();
  int checked = 0, turned_count = 0;
  cv::Mat turned;
  for (Frame& f : loaded.frames) {
    if (!second(f)) continue;
    const RenderedView render = renderModelAtPose(renderer, *f.reference, view, RenderSettings{});
    cv::rotate(f.image, turned, cv::ROTATE_180);
    ++checked;
    if (eval::objectPsnr(render.colour, render.coverage, turned) > eval::objectPsnr(render.colour, render.coverage, f.image)) {
      turned.copyTo(f.image);
      ++turned_count;
    }
  }
  std::fprintf(stderr, "eval: %s: %d of %d views of the gantry's second configuration fit their calibration turned by 180 deg: turned\n",
               spec.name.c_str(), turned_count, checked);
}

Prepared prepare(const SequenceSpec& spec, Loaded& loaded, const Settings& config) {
  Prepared p;
  p.name = spec.name;
  p.camera = loaded.camera;
  const int64_t n = int64_t(loaded.frames.size());
  if (spec.held_end > n || spec.held_begin < 0 || spec.held_begin >= spec.held_end)
    throw std::runtime_error(spec.name + ": held-out block out of range");
  // Contiguous and wholly before or after the pre-observed frames: interleaved with them, a
  // neighbouring keyframe could simply be copied.
  if (!spec.posed_stills && (spec.capture_begin < 0 || spec.capture_end > n || spec.capture_begin >= spec.capture_end ||
                             (spec.held_begin < spec.capture_end && spec.capture_begin < spec.held_end)))
    throw std::runtime_error(spec.name + ": the capture range is out of range or overlaps the held-out block");
  eval::Similarity s;  // reference -> model
  std::vector<Eigen::Vector3d> points;
  if (spec.posed_stills) {
    orientSecondConfiguration(spec, loaded, config);
    std::vector<PosedImage> views;
    for (int64_t i = 0; i < n; ++i) {
      if (i >= spec.held_begin && i < spec.held_end) continue;
      const Frame& f = loaded.frames[size_t(i)];
      if (!f.reference) continue;
      views.push_back({f.image, loaded.camera, *f.reference, 0, std::to_string(i)});
    }
    const OfflineResult built = buildFromPosedImages(views, config.capture);
    if (!built.message.empty()) throw std::runtime_error(spec.name + ": offline build failed: " + built.message);
    p.model = std::make_shared<const TexturedModel>(built.model);
    for (const auto& v : p.model->vertices) points.push_back(v.cast<double>());
    p.model_note = "offline build of " + std::to_string(views.size()) + " posed views";
  } else {
    CaptureSession session(loaded.camera, config.capture);
    for (int64_t i = spec.capture_begin; i < spec.capture_end; ++i) {
      ImageFrame frame;
      frame.image = loaded.frames[size_t(i)].image;
      frame.source_index = i;
      frame.sequence = uint64_t(i - spec.capture_begin);
      frame.timestamp_ns = i * kFrameIntervalNs;
      session.feed(frame);
    }
    if (session.model().keyframes.empty()) throw std::runtime_error(spec.name + ": the capture never bootstrapped");
    const CaptureSummary summary = session.finish();
    p.model = std::make_shared<const TexturedModel>(session.model());
    // The similarity from the reference frame into the model's, fitted on the capture frames only.
    // Camera centres alone leave the rotation loose about a nearly straight path, so a point
    // one scene depth along each optical axis is paired too (its length in model units from a
    // first fit on the centres).
    const std::vector<Eigen::Vector3d> reference_points = readColmapPoints(spec.points);
    std::vector<Eigen::Vector3d> ref, est;
    // The keyframes carry the model's final frame (finish() bundle-adjusts them; the tracked
    // trajectory is from before that); their timestamps name their frames.
    std::vector<std::pair<WorldToCamera, WorldToCamera>> pairs;
    for (const Keyframe& kf : p.model->keyframes) {
      const int64_t index = kf.timestamp_ns / kFrameIntervalNs;
      if (index < 0 || index >= n) continue;
      const auto& r = loaded.frames[size_t(index)].reference;
      if (!r) continue;
      pairs.emplace_back(*r, kf.pose);
      ref.push_back(r->cameraCentre());
      est.push_back(kf.pose.cameraCentre());
    }
    if (ref.size() < 3) throw std::runtime_error(spec.name + ": too few reference poses at the keyframes");
    s = eval::alignSimilarity(ref, est);
    std::vector<double> depths;
    for (const Eigen::Vector3d& x : reference_points) {
      const double z = pairs.front().first.apply(x).z();
      if (z > 0) depths.push_back(z);
    }
    if (!depths.empty()) {
      std::nth_element(depths.begin(), depths.begin() + depths.size() / 2, depths.end());
      const double depth = depths[depths.size() / 2];
      for (const auto& [r, e] : pairs) {
        ref.push_back(r.cameraCentre() + depth * r.opticalAxis());
        est.push_back(e.cameraCentre() + s.scale * depth * e.opticalAxis());
      }
      s = eval::alignSimilarity(ref, est);
    }
    for (const Eigen::Vector3d& x : reference_points) points.push_back(s.apply(x));
    p.model_note = "live capture of frames " + std::to_string(spec.capture_begin) + ".." + std::to_string(spec.capture_end - 1) +
                   ": " + summary.message;
  }
  for (int64_t i = spec.held_begin; i < spec.held_end; ++i) {
    const auto& r = loaded.frames[size_t(i)].reference;
    if (!r) throw std::runtime_error(spec.name + ": held-out frame " + std::to_string(i) + " has no reference pose");
    p.held.push_back(i);
    p.held_poses.push_back(toModel(*r, s));
  }
  p.box = placeBox(points, p, spec.box_width);
  return p;
}

struct HeldFrame {
  cv::Mat occluded;        // as recorded, with the box pasted (what the system sees)
  cv::Mat truth;           // undistorted, untouched (lit like the input)
  cv::Mat occluded_view;   // undistorted occluded frame (what inpainting gets)
  cv::Mat mask;            // the box in the undistorted view
};

std::vector<HeldFrame> makeHeldFrames(const Prepared& p, const Loaded& loaded, const eval::LightingChange* light) {
  const CameraIntrinsics view = p.camera.withoutDistortion();
  const ImageUndistorter undistort(p.camera);
  std::vector<HeldFrame> out;
  for (size_t j = 0; j < p.held.size(); ++j) {
    HeldFrame h;
    cv::Mat untouched = loaded.frames[size_t(p.held[j])].image.clone();
    if (light) {
      const cv::Mat depth = renderMeshDepth(*p.model, p.held_poses[j], view);
      const double t = p.held.size() > 1 ? double(j) / double(p.held.size() - 1) : 0;
      eval::applyLighting(untouched, t, *light, depth, p.held_poses[j], view);
    }
    h.occluded = untouched.clone();
    cv::Mat raw_mask, scratch = cv::Mat::zeros(view.height, view.width, untouched.type());
    eval::renderOccluder(p.box, p.held_poses[j], p.camera, h.occluded, raw_mask);
    eval::renderOccluder(p.box, p.held_poses[j], view, scratch, h.mask);
    undistort.undistort(untouched, h.truth);
    undistort.undistort(h.occluded, h.occluded_view);
    out.push_back(std::move(h));
  }
  return out;
}

// The simulated lighting change of a prepared sequence, in the model's frame and units.
eval::LightingChange lightingFor(const Prepared& p) {
  eval::LightingChange l;
  l.gain_start = {1.0, 1.0, 1.0};
  l.gain_end = {1.15, 0.9, 0.75};  // B G R: warmer and darker
  const Eigen::Vector3d up = p.box.up, centre = p.box.base_centre;
  const Eigen::Vector3d right = p.box.forward;
  const double reach = 6 * std::max(p.box.width, p.box.height);
  l.light_start = centre + reach * (up - right);
  l.light_end = centre + reach * (up + right);
  l.strength = 0.6;
  l.ambient = 0.7;
  l.falloff = reach;
  return l;
}

struct MethodResult {
  eval::RestorationScore score;
  size_t lost = 0, diminished = 0, relocalizations = 0;
  bool pipeline = false;
  double median_ms = 0;
};

// Per frame, for --frames: the registration's state and its pose error against the reference
// (rotation in degrees, camera centre in model units).
void logFrame(const char* method, const Prepared& p, size_t j, const DiminishFrameResult& f) {
  const TrackingResult& t = f.tracking;
  std::fprintf(stderr, "eval: %s: %-16s frame %lld: %-12s%s corners %d tracked %d inliers %d rms %.2f", p.name.c_str(), method,
               (long long)p.held[j], toString(f.state), f.relocalized ? " relocalized" : "", t.corners, t.tracked, t.inliers,
               t.rms_px);
  if (f.pose) {
    const WorldToCamera& r = p.held_poses[j];
    std::fprintf(stderr, "; error %.2f deg, %.4g units", rotationAngleBetween(f.pose->rotation, r.rotation) * 180 / M_PI,
                 (f.pose->cameraCentre() - r.cameraCentre()).norm());
  }
  if (!t.ok && t.failure[0]) std::fprintf(stderr, "; failure: %s", t.failure);
  std::fprintf(stderr, "\n");
}

MethodResult runPipeline(const Prepared& p, const std::vector<HeldFrame>& held, const DiminishOptions& options,
                         const RenderSettings& render, const char* method, bool log_frames) {
  DiminishPipeline pipeline(p.model, p.camera, options, render);
  pipeline.setRois({eval::boundingCylinder(p.box, 0.15)});
  eval::RestorationScorer scorer;
  MethodResult r;
  r.pipeline = true;
  cv::Mat output;
  std::vector<double> ms;
  for (size_t j = 0; j < held.size(); ++j) {
    ImageFrame frame;
    frame.image = held[j].occluded;
    frame.source_index = p.held[j];
    frame.sequence = j;
    const DiminishFrameResult f = pipeline.process(frame, output);
    if (log_frames) logFrame(method, p, j, f);
    if (!f.pose) ++r.lost;
    if (f.diminished) ++r.diminished;
    if (f.relocalized) ++r.relocalizations;
    ms.push_back(f.times.total);
    scorer.add(output, held[j].truth, held[j].mask);
  }
  std::sort(ms.begin(), ms.end());
  r.median_ms = ms.empty() ? 0 : ms[ms.size() / 2];
  r.score = scorer.result();
  return r;
}

// Posed stills build their model in the reference frame itself, so the IBR drawn at the
// reference poses is what registration without error would paste (drawn at full size, without
// colour correction): it separates what the rendering costs from what the registration costs.
// Not for video, whose reference poses reach the model through a fitted similarity.
double ibrAtReferencePoses(const Prepared& p, const std::vector<HeldFrame>& held, const DiminishOptions& options,
                           const RenderSettings& render) {
  const CameraIntrinsics view = p.camera.withoutDistortion();
  IbrRenderer renderer;
  renderer.setModel(*p.model);
  renderer.setSettings(render);
  RoiCompositor compositor;
  compositor.setBlurRadius(options.blur_radius);
  eval::RestorationScorer scorer;
  IbrFrame ibr;
  cv::Mat live, output;
  for (size_t j = 0; j < held.size(); ++j) {
    renderer.prefetch(p.held_poses[j], view);
    renderer.render(p.held_poses[j], view, ibr);
    compositor.buildMask({eval::boundingCylinder(p.box, 0.15)}, p.held_poses[j], view);
    if (held[j].occluded_view.channels() == 1)
      cv::cvtColor(held[j].occluded_view, live, cv::COLOR_GRAY2BGR);
    else
      held[j].occluded_view.copyTo(live);
    compositor.composite(live, ibr.colour, output);
    scorer.add(output, held[j].truth, held[j].mask);
  }
  return scorer.result().psnr_mask;
}

MethodResult runInpainting(const std::vector<HeldFrame>& held, eval::InpaintMethod method) {
  eval::RestorationScorer scorer;
  cv::Mat grown, out;
  const cv::Mat kernel = cv::getStructuringElement(cv::MORPH_ELLIPSE, {7, 7});
  for (const HeldFrame& h : held) {
    cv::dilate(h.mask, grown, kernel);  // covers the box's resampled edge
    eval::inpaintBaseline(h.occluded_view, grown, method, out);
    scorer.add(out, h.truth, h.mask);
  }
  MethodResult r;
  r.score = scorer.result();
  return r;
}

struct EvalArgs {
  std::vector<std::string> sequences;
  std::string json_out, images;
  int max_width = 1280;
  bool lighting = true;
  bool log_frames = false;
};

void runEval(const EvalArgs& a) {
  const fs::path data = fs::path(DIMINISH_SHARED_DIR) / "data";
  const fs::path visp = DIMINISH_VISP_IMAGES_DIR;
  const Settings& config = settings();
  const auto gpu = makeGpuContext();
  const DiminishOptions options = diminishOptionsFrom(config);
  const RenderSettings render = renderSettingsFrom(config.render);

  const std::vector<std::string> methods{"diminish", "no photometric", "nearest keyframe", "Telea", "Navier-Stokes"};
  json table = json::object();
  std::vector<std::pair<std::string, std::map<std::string, MethodResult>>> columns;
  std::map<std::string, double> at_reference;  // column -> the IBR at the reference poses (posed stills)
  std::vector<std::pair<std::string, std::string>> skipped;
  for (const SequenceSpec& spec : builtInSequences(data, visp)) {
    if (!a.sequences.empty() && std::find(a.sequences.begin(), a.sequences.end(), spec.name) == a.sequences.end()) continue;
    std::fprintf(stderr, "eval: %s: loading and pre-observing\n", spec.name.c_str());
    Loaded loaded;
    Prepared prepared;
    try {
      loaded = load(spec, a.max_width);
      prepared = prepare(spec, loaded, config);
    } catch (const std::exception& e) {
      std::fprintf(stderr, "eval: %s skipped: %s\n", spec.name.c_str(), e.what());
      table[spec.name] = {{"skipped", e.what()}};
      skipped.emplace_back(spec.name, e.what());
      continue;
    }
    std::fprintf(stderr, "eval: %s: %s; %zu keyframes, %zu vertices; box %.3g x %.3g x %.3g (model units)\n",
                 spec.name.c_str(), prepared.model_note.c_str(), prepared.model->keyframes.size(),
                 prepared.model->vertices.size(), prepared.box.width, prepared.box.depth, prepared.box.height);
    for (int lit = 0; lit < (a.lighting ? 2 : 1); ++lit) {
      const eval::LightingChange light = lightingFor(prepared);
      const auto held = makeHeldFrames(prepared, loaded, lit ? &light : nullptr);
      std::map<std::string, MethodResult> results;
      results["diminish"] = runPipeline(prepared, held, options, render, "diminish", a.log_frames);
      DiminishOptions plain = options;
      plain.photometric_registration = false;
      results["no photometric"] = runPipeline(prepared, held, plain, render, "no photometric", a.log_frames);
      RenderSettings nearest = render;
      nearest.k = 1;
      results["nearest keyframe"] = runPipeline(prepared, held, plain, nearest, "nearest keyframe", a.log_frames);
      results["Telea"] = runInpainting(held, eval::InpaintMethod::Telea);
      results["Navier-Stokes"] = runInpainting(held, eval::InpaintMethod::NavierStokes);
      const std::string column = spec.name + (lit ? " +light (simulated)" : "");
      json& entry = table[column];
      entry["frames"] = held.size();
      entry["held_out"] = {spec.held_begin, spec.held_end};
      entry["model"] = prepared.model_note;
      if (spec.posed_stills && !lit) {
        at_reference[column] = ibrAtReferencePoses(prepared, held, options, render);
        entry["ibr_at_reference_poses_psnr_mask_db"] = at_reference[column];
      }
      for (const auto& [m, r] : results) {
        entry["methods"][m] = {{"psnr_mask_db", r.score.psnr_mask}, {"ssim_mask", r.score.ssim_mask},
                               {"psnr_box_db", r.score.psnr_box},   {"ssim_box", r.score.ssim_box},
                               {"mask_pixels", r.score.mask_pixels}};
        if (r.pipeline) {
          entry["methods"][m]["frames_lost"] = r.lost;
          entry["methods"][m]["frames_diminished"] = r.diminished;
          entry["methods"][m]["relocalizations"] = r.relocalizations;
          entry["methods"][m]["median_frame_ms"] = r.median_ms;
        }
      }
      if (!a.images.empty()) {
        fs::create_directories(a.images);
        // One picture per column: input, diminished, untouched, for the middle held-out frame.
        DiminishPipeline pipeline(prepared.model, prepared.camera, options, render);
        pipeline.setRois({eval::boundingCylinder(prepared.box, 0.15)});
        cv::Mat output, picture;
        for (size_t j = 0; j <= held.size() / 2; ++j) {
          ImageFrame frame;
          frame.image = held[j].occluded;
          frame.sequence = j;
          pipeline.process(frame, output);
        }
        const HeldFrame& h = held[held.size() / 2];
        sideBySide({&h.occluded_view, &output, &h.truth}, {"input", "diminished", "untouched"}, picture);
        std::string file = column;
        std::replace_if(file.begin(), file.end(), [](char c) { return !std::isalnum(static_cast<unsigned char>(c)); }, '_');
        cv::imwrite((fs::path(a.images) / (file + ".png")).string(), picture);
      }
      columns.emplace_back(column, std::move(results));
    }
  }

  // The table: methods down, sequences across; PSNR / SSIM inside the mask.
  std::printf("## diminish eval\n\nMasked PSNR (dB) / SSIM inside the pasted box against the untouched frames; in brackets, over the\n"
              "box's bounding box. Lighting marked (simulated) is a simulated change applied to the held-out frames.\n\n");
  std::printf("| method |");
  for (const auto& c : columns) std::printf(" %s |", c.first.c_str());
  std::printf("\n|---|");
  for (size_t i = 0; i < columns.size(); ++i) std::printf("---|");
  std::printf("\n");
  for (const std::string& m : methods) {
    std::printf("| %s |", m.c_str());
    for (const auto& c : columns) {
      const MethodResult& r = c.second.at(m);
      std::printf(" %.2f / %.3f (%.2f)", r.score.psnr_mask, r.score.ssim_mask, r.score.psnr_box);
      if (r.pipeline && r.lost) std::printf(", lost %zu", r.lost);
      std::printf(" |");
    }
    std::printf("\n");
  }
  std::printf("\nTargets: diminish >= Telea + 6 dB and >= nearest keyframe + 1 dB on every sequence; photometric\n"
              "registration >= +3 dB over none under the lighting change; no frame lost.\n\n");
  bool all_met = true;
  for (const auto& [column, r] : columns) {
    const double d = r.at("diminish").score.psnr_mask;
    const bool lit = column.find("+light") != std::string::npos;
    std::printf("%s: vs Telea %+.2f dB, vs nearest keyframe %+.2f dB", column.c_str(), d - r.at("Telea").score.psnr_mask,
                d - r.at("nearest keyframe").score.psnr_mask);
    bool met = d >= r.at("Telea").score.psnr_mask + 6 && d >= r.at("nearest keyframe").score.psnr_mask + 1 &&
               r.at("diminish").lost == 0;
    if (lit) {
      const double gain = d - r.at("no photometric").score.psnr_mask;
      std::printf(", photometric gain %+.2f dB", gain);
      met = met && gain >= 3;
    }
    std::printf(", lost %zu: %s", r.at("diminish").lost, met ? "met" : "MISSED");
    if (const auto it = at_reference.find(column); it != at_reference.end())
      std::printf(" (the IBR drawn at the reference poses: %.2f dB)", it->second);
    std::printf("\n");
    all_met = all_met && met;
  }
  for (const auto& [name, why] : skipped) std::printf("%s: skipped: %s\n", name.c_str(), why.c_str());
  if (!a.json_out.empty()) {
    std::ofstream(a.json_out) << table.dump(2) << "\n";
    std::printf("\nwrote %s\n", a.json_out.c_str());
  }
  (void)all_met;
}

}  // namespace

void addEvalCommand(CLI::App& app) {
  auto a = std::make_shared<EvalArgs>();
  CLI::App* cmd = app.add_subcommand("eval", "Diminished-reality quality on real sequences with a pasted 3D occluder");
  cmd->add_option("--sequence", a->sequences, "Only these (cube, kitti07, templeRing, dino); repeatable");
  cmd->add_option("--json", a->json_out, "Write the table as JSON to this file");
  cmd->add_option("--images", a->images, "Write one side-by-side picture per sequence into this folder");
  cmd->add_option("--max-width", a->max_width, "Downscale frames wider than this (large captures)")->capture_default_str();
  cmd->add_flag("!--no-lighting", a->lighting, "Skip the simulated lighting change");
  cmd->add_flag("--frames", a->log_frames, "Log each held-out frame's registration (state, failure, pose error) to stderr");
  cmd->callback([a] {
    try {
      runEval(*a);
    } catch (const std::exception& e) {
      std::cerr << "diminish: eval: " << e.what() << "\n";
      exitCode() = 1;
    }
  });
}

}  // namespace diminish::tool
