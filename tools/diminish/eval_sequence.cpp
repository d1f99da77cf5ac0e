#include "tools/diminish/eval_sequence.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <regex>
#include <set>
#include <sstream>
#include <stdexcept>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <toml++/toml.h>

#include "algo/capture/capture_session.h"
#include "algo/capture/offline_build.h"
#include "algo/core/frame_range.h"
#include "algo/diminish/mesh_depth.h"
#include "algo/eval/box_placement.h"
#include "algo/eval/lighting.h"
#include "algo/eval/trajectory.h"
#include "hal/camera/datasets/readers.h"
#include "hal/camera/replay/open_replay_source.h"

namespace diminish::tool {

namespace fs = std::filesystem;

std::string FrameBlock::text() const { return std::to_string(begin) + ":" + std::to_string(end); }

PathVariables defaultPathVariables() {
  return {{"shared", DIMINISH_SHARED_DIR}, {"visp", DIMINISH_VISP_IMAGES_DIR}};
}

std::vector<fs::path> builtInSequenceFiles() {
  std::vector<fs::path> files;
  const fs::path dir = fs::path(DIMINISH_SOURCE_DIR) / "config/eval";
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(dir, ec))
    if (entry.path().extension() == ".toml") files.push_back(entry.path());
  std::sort(files.begin(), files.end());
  return files;
}

std::vector<SequenceFile> selectSequences(const std::vector<std::string>& given, const std::vector<std::string>& names) {
  const PathVariables variables = defaultPathVariables();
  std::vector<fs::path> files(given.begin(), given.end());
  const bool built_in = files.empty();
  if (built_in) files = builtInSequenceFiles();
  if (files.empty()) throw std::runtime_error("no sequence files in " + (fs::path(DIMINISH_SOURCE_DIR) / "config/eval").string());
  std::vector<SequenceFile> out;
  for (const fs::path& file : files) {
    auto spec = readSequenceFile(file, variables);
    if (!spec) throw std::runtime_error(spec.error());
    if (built_in && !names.empty() && std::find(names.begin(), names.end(), spec->name) == names.end()) continue;
    out.push_back(*spec);
  }
  for (const std::string& name : names)
    if (std::none_of(out.begin(), out.end(), [&](const SequenceFile& s) { return s.name == name; }))
      throw std::runtime_error("no sequence named " + name + (built_in ? " among the built-in ones (config/eval/)" : " among the files given"));
  return out;
}

namespace {

// Field-by-field reading of one file: each error is "FILE: FIELD: why".
class FieldReader {
 public:
  FieldReader(const fs::path& file, const toml::table& table, const PathVariables& variables)
      : file_(file), table_(table), variables_(variables) {}

  Failure fail(const std::string& field, const std::string& why) const {
    return Failure{file_.string() + ": " + field + ": " + why};
  }

  // Every key must be one the format knows: a misspelt optional field would otherwise be ignored.
  std::optional<Failure> unknownKeys(const std::set<std::string>& known) const {
    for (const auto& [key, node] : table_)
      if (!known.count(std::string(key.str()))) return fail(std::string(key.str()), "not a field of a sequence file (docs/eval.md)");
    return std::nullopt;
  }

  bool has(const std::string& field) const { return table_.contains(field); }
  const toml::node* node(const std::string& field) const { return table_.get(field); }

  Result<std::string> string(const std::string& field) const {
    const toml::node* n = table_.get(field);
    if (!n) return fail(field, "missing");
    const auto* s = n->as_string();
    if (!s) return fail(field, "must be a string");
    return expand(field, s->get());
  }

  Result<double> number(const std::string& field) const {
    const toml::node* n = table_.get(field);
    if (!n) return fail(field, "missing");
    if (const auto* f = n->as_floating_point()) return f->get();
    if (const auto* i = n->as_integer()) return double(i->get());
    return fail(field, "must be a number");
  }

  // A path: ${variables} expanded, relative to the file's folder.
  Result<fs::path> path(const std::string& field, bool must_exist) const {
    auto text = string(field);
    if (!text) return Failure{text.error()};
    if (text->empty()) return fail(field, "is empty");
    fs::path p = *text;
    if (p.is_relative()) p = file_.parent_path() / p;
    std::error_code ec;
    if (must_exist && !fs::exists(p, ec)) return fail(field, p.string() + " does not exist");
    return p;
  }

  Result<std::string> expand(const std::string& field, std::string text) const {
    static const std::regex variable(R"(\$\{([A-Za-z_][A-Za-z0-9_]*)\})");
    std::smatch m;
    std::string out;
    while (std::regex_search(text, m, variable)) {
      const auto it = variables_.find(m[1].str());
      if (it == variables_.end()) return fail(field, "unknown variable ${" + m[1].str() + "} (known: ${shared}, ${visp})");
      out += m.prefix().str() + it->second;
      text = m.suffix().str();
    }
    return out + text;
  }

 private:
  const fs::path& file_;
  const toml::table& table_;
  const PathVariables& variables_;
};

Result<FrameBlock> blockFrom(const FieldReader& r, const std::string& field, const std::string& text) {
  auto range = parseFrameRange(text);
  if (!range) return r.fail(field, "\"" + text + "\": " + range.error());
  if (!range->end) return r.fail(field, "\"" + text + "\": give both ends (A:B, B one past the last frame)");
  return FrameBlock{range->begin, *range->end};
}

Result<CameraIntrinsics> inlineIntrinsics(const FieldReader& r, const toml::table& t) {
  const auto get = [&](const char* key, double fallback, bool required) -> Result<double> {
    const toml::node* n = t.get(key);
    if (!n) {
      if (required) return r.fail(std::string("intrinsics.") + key, "missing");
      return fallback;
    }
    if (const auto* f = n->as_floating_point()) return f->get();
    if (const auto* i = n->as_integer()) return double(i->get());
    return r.fail(std::string("intrinsics.") + key, "must be a number");
  };
  static const std::set<std::string> known{"fx", "fy", "cx", "cy", "width", "height", "k1", "k2", "p1", "p2", "k3"};
  for (const auto& [key, node] : t)
    if (!known.count(std::string(key.str())))
      return r.fail("intrinsics." + std::string(key.str()), "not an intrinsics field (fx fy cx cy [width height] [k1 k2 p1 p2 k3])");
  double v[11];
  const char* names[] = {"fx", "fy", "cx", "cy", "width", "height", "k1", "k2", "p1", "p2", "k3"};
  for (int i = 0; i < 11; ++i) {
    auto x = get(names[i], 0, i < 4);
    if (!x) return Failure{x.error()};
    if (!std::isfinite(*x)) return r.fail(std::string("intrinsics.") + names[i], "must be finite");
    v[i] = *x;
  }
  if (!(v[0] > 0) || !(v[1] > 0)) return r.fail("intrinsics", "fx and fy must be positive");
  if (v[4] < 0 || v[5] < 0 || v[4] != std::floor(v[4]) || v[5] != std::floor(v[5]))
    return r.fail("intrinsics", "width and height must be whole numbers of pixels");
  CameraIntrinsics c = CameraIntrinsics::pinhole(int(v[4]), int(v[5]), v[0], v[1], v[2], v[3]);
  for (int i = 0; i < 5; ++i) c.distortion[size_t(i)] = v[6 + i];
  return c;
}

}  // namespace

Result<SequenceFile> readSequenceFile(const fs::path& file, const PathVariables& variables) {
  toml::table root;
  try {
    root = toml::parse_file(file.string());
  } catch (const toml::parse_error& e) {
    std::ostringstream why;
    why << file.string() << ":" << e.source().begin.line << ": " << e.description();
    return Failure{why.str()};
  }
  const FieldReader r(file, root, variables);
  if (auto bad = r.unknownKeys({"name", "source", "intrinsics", "reference", "points", "capture", "held_out", "box_width", "max_width"}))
    return *bad;
  SequenceFile s;
  s.file = file;

  auto name = r.string("name");
  if (!name) return Failure{name.error()};
  if (name->empty() || name->find_first_of(" \t\n/|") != std::string::npos)
    return r.fail("name", "must be a non-empty word (no spaces, '/' or '|')");
  s.name = *name;

  // The source: a replay spec, "kind:path" or a path; its path is resolved like any other.
  auto source = r.string("source");
  if (!source) return Failure{source.error()};
  std::string kind, path = *source;
  if (const size_t colon = path.find(':'); colon != std::string::npos) {
    const std::string prefix = path.substr(0, colon);
    const auto& kinds = hal::replayKinds();
    if (std::find(kinds.begin(), kinds.end(), prefix) != kinds.end()) {
      kind = prefix + ":";
      path = path.substr(colon + 1);
    }
  }
  if (path.empty()) return r.fail("source", "no path");
  fs::path source_path = path;
  if (source_path.is_relative()) source_path = file.parent_path() / source_path;
  std::error_code ec;
  if (!fs::exists(source_path, ec)) return r.fail("source", source_path.string() + " does not exist");
  s.source = kind + source_path.string();

  if (const toml::node* n = r.node("intrinsics")) {
    if (n->is_string()) {
      auto p = r.path("intrinsics", true);
      if (!p) return Failure{p.error()};
      s.intrinsics_file = *p;
    } else if (const toml::table* t = n->as_table()) {
      auto c = inlineIntrinsics(r, *t);
      if (!c) return Failure{c.error()};
      s.intrinsics = *c;
    } else {
      return r.fail("intrinsics", "must be a file name or a table { fx, fy, cx, cy, ... }");
    }
  }

  auto reference = r.string("reference");
  if (!reference) return Failure{reference.error()};
  if (*reference != "dataset") {
    auto p = r.path("reference", true);
    if (!p) return Failure{p.error()};
    s.reference = *p;
  }
  if (r.has("points")) {
    auto p = r.path("points", true);
    if (!p) return Failure{p.error()};
    s.points = *p;
  }

  auto capture = r.string("capture");
  if (!capture) return Failure{capture.error()};
  if (*capture == "posed-stills") {
    s.posed_stills = true;
  } else {
    auto block = blockFrom(r, "capture", *capture);
    if (!block) return Failure{block.error()};
    s.capture = *block;
  }

  const toml::node* held = r.node("held_out");
  if (!held) return r.fail("held_out", "missing");
  const toml::array* blocks = held->as_array();
  if (!blocks || blocks->empty()) return r.fail("held_out", "must be a non-empty list of \"A:B\" blocks");
  for (size_t i = 0; i < blocks->size(); ++i) {
    const std::string field = "held_out[" + std::to_string(i) + "]";
    const auto* text = blocks->get(i)->as_string();
    if (!text) return r.fail(field, "must be a string \"A:B\"");
    auto block = blockFrom(r, field, text->get());
    if (!block) return Failure{block.error()};
    for (size_t j = 0; j < s.held_out.size(); ++j)
      if (block->overlaps(s.held_out[j])) return r.fail(field, block->text() + " overlaps held_out[" + std::to_string(j) + "]");
    if (!s.posed_stills && block->overlaps(s.capture))
      return r.fail(field, block->text() + " overlaps the capture " + s.capture.text() +
                               " (a held-out frame must not be pre-observed)");
    s.held_out.push_back(*block);
  }

  if (r.has("box_width")) {
    auto w = r.number("box_width");
    if (!w) return Failure{w.error()};
    if (!(*w > 0 && *w < 1)) return r.fail("box_width", "must be a fraction of the image width, between 0 and 1");
    s.box_width = *w;
  }
  if (r.has("max_width")) {
    const auto* i = r.node("max_width")->as_integer();
    if (!i || i->get() < 0) return r.fail("max_width", "must be a whole number of pixels (0: no limit)");
    s.max_width = int(i->get());
  }
  return s;
}

// ---- Loading ----

namespace {

constexpr int64_t kFrameIntervalNs = 33'333'333;  // the capture is fed 30 Hz timestamps

cv::Mat readImage(const fs::path& path) {
  cv::Mat image = cv::imread(path.string(), cv::IMREAD_UNCHANGED);
  if (image.empty()) throw std::runtime_error("cannot read " + path.string());
  if (image.depth() != CV_8U) image.convertTo(image, CV_8U, image.depth() == CV_16U ? 1.0 / 257 : 1.0);
  if (image.channels() == 4) cv::cvtColor(image, image, cv::COLOR_BGRA2BGR);
  return image;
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
  if (points.empty()) throw std::runtime_error(file.string() + ": no points (a COLMAP points3D.txt: ID X Y Z ...)");
  return points;
}

}  // namespace

LoadedSequence loadSequence(const SequenceFile& spec, int max_width) {
  const std::string where = spec.file.string() + ": ";
  hal::ReplaySourceOptions options;
  options.intrinsics_file = spec.intrinsics_file;
  options.intrinsics = spec.intrinsics;
  auto dataset = hal::openDataset(spec.source, options);
  if (!dataset) throw std::runtime_error(where + "source: " + dataset.error());
  LoadedSequence out;
  out.spec = spec;
  std::map<int64_t, WorldToCamera> reference;
  if (!spec.reference.empty()) {
    auto poses = hal::readTrajectory(spec.reference);
    if (!poses) throw std::runtime_error(where + "reference: " + poses.error());
    for (const auto& p : *poses) reference[int64_t(std::llround(p.stamp))] = p.camera_to_world.inverse();
  }
  if (dataset->views.empty()) throw std::runtime_error(where + "source: no frames");
  const CameraIntrinsics* k = dataset->intrinsicsOf(0);
  if (!k) throw std::runtime_error(where + "intrinsics: the source carries none; give them in the file");
  out.camera = *k;
  if (spec.max_width > 0) max_width = spec.max_width;
  double scale = 1;
  if (max_width > 0 && out.camera.width > max_width) {
    scale = double(max_width) / out.camera.width;
    out.camera = out.camera.resized(max_width, int(std::lround(out.camera.height * scale)));
  }
  for (size_t i = 0; i < dataset->views.size(); ++i) {
    const hal::DatasetView& v = dataset->views[i];
    SequenceFrame f;
    f.image = readImage(v.image_path);
    if (scale != 1) cv::resize(f.image, f.image, {out.camera.width, out.camera.height}, 0, 0, cv::INTER_AREA);
    if (f.image.cols != out.camera.width || f.image.rows != out.camera.height)
      throw std::runtime_error(where + "source: frame " + std::to_string(i) + " is not the size of the first");
    if (spec.reference.empty())
      f.reference = v.ground_truth;
    else if (auto it = reference.find(int64_t(i)); it != reference.end())
      f.reference = it->second;
    if (const CameraIntrinsics* own = dataset->intrinsicsOf(i); own && !(*own == *k))
      throw std::runtime_error(where + "source: views with different intrinsics are not supported by eval");
    out.frames.push_back(std::move(f));
  }

  // The blocks against what was read.
  const int64_t n = int64_t(out.frames.size());
  const auto posed = [&](const FrameBlock& b) {
    int64_t c = 0;
    for (int64_t i = std::max<int64_t>(0, b.begin); i < std::min(n, b.end); ++i) c += out.frames[size_t(i)].reference ? 1 : 0;
    return c;
  };
  const std::string of = " of the " + std::to_string(n) + " frames";
  if (!spec.posed_stills) {
    if (spec.capture.end > n) throw std::runtime_error(where + "capture: " + spec.capture.text() + " reaches past the last" + of);
    if (posed(spec.capture) < 3)
      throw std::runtime_error(where + "reference: covers " + std::to_string(posed(spec.capture)) + " of the capture frames " +
                               spec.capture.text() + " (at least 3 are needed to map it into the model)");
    if (spec.points.empty())
      throw std::runtime_error(where + "points: missing (video needs the reference's 3D points to stand the box on)");
  }
  int64_t training = 0;
  for (int64_t i = 0; i < n; ++i) training += out.frames[size_t(i)].reference ? 1 : 0;
  for (size_t b = 0; b < spec.held_out.size(); ++b) {
    const FrameBlock& block = spec.held_out[b];
    const std::string field = "held_out[" + std::to_string(b) + "]: ";
    if (block.end > n) throw std::runtime_error(where + field + block.text() + " reaches past the last" + of);
    if (posed(block) != block.end - block.begin)
      throw std::runtime_error(where + "reference: covers only " + std::to_string(posed(block)) + " of the held-out frames " +
                               block.text());
    if (spec.posed_stills && training - posed(block) < 3)
      throw std::runtime_error(where + field + "leaves fewer than 3 posed views to build the model from");
  }
  return out;
}

namespace {

// A still or rotation-only model is its first keyframe's camera frame, with the plane or sphere at
// depth 1: the reference maps into it through that frame's reference pose, scaled so that the
// reference points' median depth there is 1 (where the proxy is). Camera centres alone could not
// fix the similarity: there is only one.
eval::Similarity stillCameraSimilarity(const TexturedModel& model, const LoadedSequence& loaded,
                                       const std::vector<Eigen::Vector3d>& reference_points, const SequenceFile& spec) {
  const int64_t index = model.keyframes.front().timestamp_ns / kFrameIntervalNs;
  if (index < 0 || index >= int64_t(loaded.frames.size()) || !loaded.frames[size_t(index)].reference)
    throw std::runtime_error(spec.file.string() + ": reference: has no pose for frame " + std::to_string(index) +
                             ", the model's first keyframe");
  const WorldToCamera& r = *loaded.frames[size_t(index)].reference;
  std::vector<double> depths;
  for (const Eigen::Vector3d& x : reference_points)
    if (const double z = r.apply(x).z(); z > 0) depths.push_back(z);
  if (depths.empty())
    throw std::runtime_error(spec.file.string() + ": points: none in front of the still camera (frame " +
                             std::to_string(index) + ")");
  std::nth_element(depths.begin(), depths.begin() + depths.size() / 2, depths.end());
  const double depth = depths[depths.size() / 2];
  eval::Similarity s;
  s.scale = 1.0 / depth;
  s.rotation = r.rotation;
  s.translation = r.translation / depth;
  return s;
}

}  // namespace

PreparedBlock prepareBlock(const LoadedSequence& loaded, const FrameBlock& block, const Settings& config) {
  const SequenceFile& spec = loaded.spec;
  PreparedBlock p;
  p.name = spec.name + " " + block.text();
  p.camera = loaded.camera;
  p.block = block;
  const int64_t n = int64_t(loaded.frames.size());
  eval::Similarity s;  // reference -> model
  std::vector<Eigen::Vector3d> points;
  if (spec.posed_stills) {
    std::vector<PosedImage> views;
    for (int64_t i = 0; i < n; ++i) {
      if (block.contains(i)) continue;
      const SequenceFrame& f = loaded.frames[size_t(i)];
      if (!f.reference) continue;
      views.push_back({f.image, loaded.camera, *f.reference, 0, std::to_string(i)});
    }
    const OfflineResult built = buildFromPosedImages(views, config.capture);
    if (!built.message.empty()) throw std::runtime_error(p.name + ": offline build failed: " + built.message);
    p.model = std::make_shared<const TexturedModel>(built.model);
    // Posed stills build in the reference frame itself: points given are already in the model's.
    if (spec.points.empty()) {
      for (const auto& v : p.model->vertices) points.push_back(v.cast<double>());
    } else {
      points = readColmapPoints(spec.points);
    }
    p.model_note = "offline build of " + std::to_string(views.size()) + " posed views";
  } else {
    CaptureSession session(loaded.camera, config.capture);
    for (int64_t i = spec.capture.begin; i < spec.capture.end; ++i) {
      ImageFrame frame;
      frame.image = loaded.frames[size_t(i)].image;
      frame.source_index = i;
      frame.sequence = uint64_t(i - spec.capture.begin);
      frame.timestamp_ns = i * kFrameIntervalNs;
      session.feed(frame);
    }
    if (const std::string why = session.noModelReason(); !why.empty()) throw std::runtime_error(p.name + ": " + why);
    const CaptureSummary summary = session.finish();
    p.model = std::make_shared<const TexturedModel>(session.model());
    const std::vector<Eigen::Vector3d> reference_points = readColmapPoints(spec.points);
    if (p.model->metadata.camera_motion != "parallax") {  // still or rotation: one camera centre
      s = stillCameraSimilarity(*p.model, loaded, reference_points, spec);
      for (const Eigen::Vector3d& x : reference_points) points.push_back(s.apply(x));
      p.model_note = "live capture of frames " + spec.capture.text() + ": " + summary.message;
    } else {
    // The similarity from the reference frame into the model's, fitted on the capture frames only.
    // Camera centres alone leave the rotation loose about a nearly straight path, so a point
    // one scene depth along each optical axis is paired too (its length in model units from a
    // first fit on the centres).
    std::vector<Eigen::Vector3d> ref, est;
    // The keyframes carry the model's final frame (finish() bundle-adjusts them); their
    // timestamps name their frames.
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
    if (ref.size() < 3)
      throw std::runtime_error(spec.file.string() + ": reference: covers " + std::to_string(ref.size()) +
                               " of the capture's keyframes (at least 3 are needed)");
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
    p.model_note = "live capture of frames " + spec.capture.text() + ": " + summary.message;
    }
  }
  for (int64_t i = block.begin; i < block.end; ++i) {
    p.held.push_back(i);
    p.held_poses.push_back(toModel(*loaded.frames[size_t(i)].reference, s));
  }
  const auto note = [&](const std::string& text) { std::fprintf(stderr, "eval: %s: %s\n", p.name.c_str(), text.c_str()); };
  try {
    p.box = eval::placeHeldOutBox(points, *p.model, p.camera.withoutDistortion(), p.held_poses, spec.box_width, note);
  } catch (const std::runtime_error& e) {
    throw std::runtime_error(p.name + ": " + e.what());
  }
  return p;
}

namespace {

eval::LightingChange lightingFor(const PreparedBlock& p) {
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

double medianDepth(const cv::Mat& depth) {
  std::vector<float> z;
  for (int y = 0; y < depth.rows; ++y) {
    const float* row = depth.ptr<float>(y);
    for (int x = 0; x < depth.cols; ++x)
      if (row[x] > 0) z.push_back(row[x]);
  }
  if (z.empty()) return 0;
  std::nth_element(z.begin(), z.begin() + z.size() / 2, z.end());
  return z[z.size() / 2];
}

}  // namespace

std::vector<HeldFrame> makeHeldFrames(const PreparedBlock& p, const LoadedSequence& loaded, bool lit) {
  const CameraIntrinsics view = p.camera.withoutDistortion();
  const ImageUndistorter undistort(p.camera);
  const eval::LightingChange light = lightingFor(p);
  std::vector<HeldFrame> out;
  for (size_t j = 0; j < p.held.size(); ++j) {
    HeldFrame h;
    cv::Mat untouched = loaded.frames[size_t(p.held[j])].image.clone();
    const cv::Mat depth = renderMeshDepth(*p.model, p.held_poses[j], view);
    h.median_depth = medianDepth(depth);
    if (lit) {
      const double t = p.held.size() > 1 ? double(j) / double(p.held.size() - 1) : 0;
      eval::applyLighting(untouched, t, light, depth, p.held_poses[j], view);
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

}  // namespace diminish::tool
