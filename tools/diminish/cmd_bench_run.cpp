// `diminish bench run`: the whole diminish loop (source -> tracking -> colour ratios -> IBR ->
// composite -> output), not its stages in isolation. A camera thread delivers the real ViSP cube
// frames, upscaled to each size, at a fixed rate into a freshest-frame slot (a frame replaced
// before the loop took it is dropped); the loop thread runs DiminishPipeline and marks each
// output ready. Latency is frame arrival to output ready. The same harness with the pipeline
// disabled (undistort and pass through) is the baseline, run in the same invocation.
// docs/diminish.md holds a run's tables.
#include <malloc.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <mutex>
#include <thread>
#include <utility>
#include <vector>

#include <Eigen/Geometry>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "algo/diminish/relocalizer.h"
#include "algo/diminish/roi.h"
#include "algo/eval/occluder.h"
#include "generated/build_config.h"
#include "hal/camera/datasets/readers.h"
#include "tools/diminish/commands.h"
#include "tools/diminish/run_support.h"

namespace diminish::tool {

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

struct Options {
  int frames = 300;
  double fps = 60;
  // 1280x720 at 60 fps as before, and at 30 fps, the rate a 720p camera of such a board gives (the
  // issue's target there, >= 30 fps with <= 1% dropped, is one of a 30 fps camera).
  std::vector<std::string> sizes{"640x480", "1280x720", "1280x720@30"};
  // Rows with models of this many keyframes (the captured ones plus renders between them: see
  // denseKeyframes), at these sizes.
  std::vector<int> keyframes{400, 2000};
  std::vector<std::string> keyframe_sizes{"640x480", "1280x720@30"};
  // Rows with a still camera's model (issue 20): frames 0..11 captured, 12..16 played.
  std::vector<std::string> still_sizes{"640x480"};
  int capture_end = 56;
};

constexpr int kStillCaptureEnd = 12, kStillEnd = 17;  // the cube's camera is still until frame 17

struct Percentiles {
  double median = 0, p99 = 0;
};
Percentiles percentiles(std::vector<double> v) {
  if (v.empty()) return {};
  std::sort(v.begin(), v.end());
  return {v[v.size() / 2], v[std::min(v.size() - 1, v.size() * 99 / 100)]};
}

// One frame slot between the camera thread and the loop: the loop always takes the freshest.
struct FreshestSlot {
  std::mutex mutex;
  std::condition_variable ready;
  ImageFrame frame;
  Clock::time_point arrival;
  bool full = false, done = false;
  size_t dropped = 0;
};

struct RunResult {
  std::vector<double> latency_ms;
  std::vector<RenderStats> renders;  // the renderer's own split of each frame it drew
  std::vector<DiminishStageTimes> stages;
  size_t delivered = 0, processed = 0, dropped = 0, diminished = 0, lost = 0;
  // Frames dropped while the frame before them was tracked (not relocalized): the steady state.
  // A relocalization takes several frame intervals (the frames pass through meanwhile), and the
  // frames that arrive during it are counted apart.
  size_t dropped_tracking = 0;
  double seconds = 0;
};

RunResult drive(DiminishPipeline& pipeline, const std::vector<cv::Mat>& sequence, const Options& o) {
  FreshestSlot slot;
  RunResult result;
  // Ping-pong through the frames so that the camera never jumps.
  std::vector<size_t> order;
  for (size_t i = 0; order.size() < size_t(o.frames); ++i) {
    const size_t period = 2 * (sequence.size() - 1);
    const size_t k = i % period;
    order.push_back(k < sequence.size() ? k : period - k);
  }
  const auto interval = std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(1.0 / o.fps));
  const Clock::time_point begin = Clock::now();
  std::thread camera([&] {
    for (size_t i = 0; i < order.size(); ++i) {
      std::this_thread::sleep_until(begin + i * interval);
      std::lock_guard lock(slot.mutex);
      if (slot.full) ++slot.dropped;
      slot.frame.image = sequence[order[i]];  // shares the pixels, as a device buffer would be
      slot.frame.sequence = i;
      slot.frame.source_index = int64_t(order[i]);
      slot.arrival = Clock::now();
      slot.full = true;
      slot.ready.notify_one();
    }
    std::lock_guard lock(slot.mutex);
    slot.done = true;
    slot.ready.notify_one();
  });
  ImageFrame frame;
  cv::Mat output;
  result.latency_ms.reserve(order.size());
  result.stages.reserve(order.size());
  result.renders.reserve(order.size());
  bool last_tracked = false;  // the frame processed last was tracked (or passed through, diminish off)
  uint64_t last_sequence = 0;
  while (true) {
    Clock::time_point arrival;
    {
      std::unique_lock lock(slot.mutex);
      slot.ready.wait(lock, [&] { return slot.full || slot.done; });
      if (!slot.full) break;
      std::swap(frame, slot.frame);
      arrival = slot.arrival;
      slot.full = false;
    }
    const DiminishFrameResult r = pipeline.process(frame, output);
    result.latency_ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - arrival).count());
    if (last_tracked && frame.sequence > last_sequence + 1) result.dropped_tracking += frame.sequence - last_sequence - 1;
    last_tracked = !pipeline.enabled() || (r.pose.has_value() && !r.relocalized);
    last_sequence = frame.sequence;
    result.stages.push_back(r.times);
    if (r.pose) result.renders.push_back(pipeline.renderer().stats());
    ++result.processed;
    if (r.diminished) ++result.diminished;
    if (pipeline.enabled() && !r.pose) ++result.lost;
  }
  camera.join();
  result.seconds = std::chrono::duration<double>(Clock::now() - begin).count();
  result.delivered = order.size();
  result.dropped = slot.dropped;
  return result;
}

// WIDTHxHEIGHT, or WIDTHxHEIGHT@FPS for a camera of another rate than --fps.
struct SizeSpec {
  cv::Size size;
  double fps = 0;  // 0: --fps
};
SizeSpec parseSize(const std::string& text) {
  int w = 0, h = 0, used = 0;
  double fps = 0;
  const int n = std::sscanf(text.c_str(), "%dx%d%n@%lf%n", &w, &h, &used, &fps, &used);
  if (n < 2 || w <= 0 || h <= 0 || size_t(used) != text.size() || (n == 3 && !(fps >= 1 && fps <= 1000)))
    throw std::invalid_argument("--sizes: '" + text + "' is not WIDTHxHEIGHT or WIDTHxHEIGHT@FPS (1 to 1000)");
  return {{w, h}, n == 3 ? fps : 0};
}

// The model captured at the native size, its keyframes upscaled with the frames.
TexturedModel resizedModel(const TexturedModel& model, cv::Size size) {
  TexturedModel out = model;
  for (Keyframe& kf : out.keyframes) {
    cv::resize(kf.image, kf.image, size, 0, 0, cv::INTER_LINEAR);
    kf.intrinsics = kf.intrinsics.resized(size.width, size.height);
  }
  return out;
}

// Keyframes for the large-model rows: IBR renders of the captured model at `count` poses between
// consecutive captured keyframes along the capture path (rotation slerped, centre interpolated),
// each jittered by up to 0.5 degrees and 0.5% of its distance to the scene, as a long capture
// with dense keyframes holds them. Grey like the camera's frames, black where the mesh does not
// reach, drawn in the pinhole view of the captured keyframes.
std::vector<Keyframe> denseKeyframes(const TexturedModel& captured, int count, const RenderSettings& settings) {
  std::vector<Keyframe> out;
  const std::vector<Keyframe>& path = captured.keyframes;
  if (count <= 0 || path.size() < 2) return out;
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3f& v : captured.vertices) centroid += v.cast<double>();
  centroid /= double(std::max<size_t>(1, captured.vertices.size()));
  IbrRenderer renderer;
  renderer.setModel(captured);
  renderer.setSettings(settings);
  const CameraIntrinsics view = path.front().intrinsics.withoutDistortion();
  cv::RNG rng(1);
  IbrFrame drawn;
  int64_t id = 0;
  for (const Keyframe& kf : path) id = std::max(id, kf.id + 1);
  for (int m = 0; m < count; ++m) {
    const double u = (m + 0.5) / count * double(path.size() - 1);
    const size_t i = std::min(path.size() - 2, size_t(u));
    const double t = u - double(i);
    const Eigen::Quaterniond qa(path[i].pose.rotation), qb(path[i + 1].pose.rotation);
    const Eigen::Vector3d centre = (1 - t) * path[i].pose.cameraCentre() + t * path[i + 1].pose.cameraCentre();
    Eigen::Vector3d axis(rng.gaussian(1), rng.gaussian(1), rng.gaussian(1));
    const Eigen::AngleAxisd jitter(rng.uniform(-0.5, 0.5) * M_PI / 180, axis.normalized());
    Eigen::Vector3d shift(rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0));
    const Eigen::Vector3d moved = centre + 0.005 * (centre - centroid).norm() * shift / std::max(1.0, shift.norm());
    Keyframe kf;
    kf.id = id++;
    kf.intrinsics = view;
    kf.pose.rotation = (jitter.toRotationMatrix() * qa.slerp(t, qb).toRotationMatrix());
    kf.pose.translation = -kf.pose.rotation * moved;
    renderer.prefetch(kf.pose, view);
    renderer.render(kf.pose, view, drawn);
    cv::cvtColor(drawn.colour, kf.image, cv::COLOR_BGRA2GRAY);
    out.push_back(std::move(kf));
  }
  return out;
}

void runBench(const Options& o) {
  for (const std::string& text : o.sizes) parseSize(text);  // a bad size is refused before the capture
  for (const std::string& text : o.keyframe_sizes) parseSize(text);
  for (const std::string& text : o.still_sizes)
    if (text != "none") parseSize(text);
  mallopt(M_MMAP_THRESHOLD, 256 << 20);  // keep big buffers off mmap: no page faults per frame
  mallopt(M_TRIM_THRESHOLD, 1 << 30);
  const fs::path cube_dir = fs::path(DIMINISH_VISP_IMAGES_DIR) / "cube";
  const fs::path intrinsics_file = fs::path(DIMINISH_SOURCE_DIR) / "config/demo/visp-cube-intrinsics.txt";
  auto native = hal::readIntrinsicsText(intrinsics_file, {384, 288});
  if (!native) throw std::runtime_error(native.error());
  std::vector<cv::Mat> frames;
  for (int i = 0; i < 80; ++i) {
    char name[32];
    std::snprintf(name, sizeof name, "image.%04d.pgm", i);
    cv::Mat image = cv::imread((cube_dir / name).string(), cv::IMREAD_GRAYSCALE);
    if (image.empty()) throw std::runtime_error("cannot read " + (cube_dir / name).string() + " (install visp-images-data)");
    frames.push_back(image);
  }
  const Settings& config = settings();
  const auto gpu = makeGpuContext();
  const hal::GpuContextInfo& info = gpu->info();

  // Pre-observation on the first frames at the native size.
  CaptureSession session(*native, config.capture);
  for (int i = 0; i < o.capture_end; ++i) {
    ImageFrame f;
    f.image = frames[size_t(i)];
    f.sequence = uint64_t(i);
    f.source_index = i;
    session.feed(f);
  }
  if (session.model().keyframes.empty()) throw std::runtime_error("the capture of the cube sequence never bootstrapped");
  session.finish();
  const TexturedModel& captured = session.model();

  std::printf("## diminish bench run\n\nGPU: %s | %s. ViSP cube frames %d..79 (real, upscaled), played ping-pong at %.0f fps into a\n"
              "freshest-frame slot, %d frames per row; model: %zu keyframes, %zu vertices. Latency = frame arrival to output\n"
              "ready, ms as median / p99. Stage split: one loop thread (llvmpipe and OpenCV use both cores within a stage); the\n"
              "colour ratios of frame t are estimated on a worker thread while frame t+1 is undistorted and tracked, and the\n"
              "tracking reference for frame t+1 while frame t is composited, and a relocalization while the frames that\n"
              "arrive meanwhile pass through (diminish.background_* settings). Large models: the captured keyframes plus IBR\n"
              "renders of the captured model between them along the capture path (jittered 0.5 deg, 0.5%%), which the\n"
              "relocalizer leaves out (they carry no features); layer uploads = keyframe images uploaded to the texture\n"
              "cache per rendered frame (its budget: render.texture_budget_mib). Still rows: a still camera's model (one\n"
              "keyframe on a plane) captured on the still frames 0..11, frames 12..16 played.\n",
              info.gl_renderer.c_str(), info.gl_version.c_str(), o.capture_end, o.fps, o.frames, captured.keyframes.size(),
              captured.vertices.size());
  std::printf("\n| size | model keyframes | run | latency | throughput fps | dropped | of them after a tracked frame | diminished | lost | layer uploads / frame |\n"
              "|---|---|---|---|---|---|---|---|---|---|\n");
  struct StageRow {
    std::string size;
    RunResult run;
  };
  std::vector<StageRow> stage_rows;
  // One size, one model, the frames [first, last) of the cube played ping-pong.
  const auto benchFrames = [&](const std::string& text, const TexturedModel& model, const std::string& column,
                               const std::string& model_cell, size_t first, size_t last) {
    const SizeSpec spec = parseSize(text);
    const cv::Size size = spec.size;
    Options at_rate = o;
    if (spec.fps > 0) at_rate.fps = spec.fps;
    const CameraIntrinsics camera = native->resized(size.width, size.height);
    std::vector<cv::Mat> sequence;
    for (size_t i = first; i < last; ++i) {
      cv::Mat up;
      cv::resize(frames[i], up, size, 0, 0, cv::INTER_LINEAR);
      sequence.push_back(up);
    }
    DiminishPipeline pipeline(std::make_shared<const TexturedModel>(model), camera, diminishOptionsFrom(config),
                              renderSettingsFrom(config.render));
    // An ROI on the table in the middle of the first frame, placed as a user's click would be.
    // The first frame until it is tracked (a relocalization on the worker is waited for: the
    // warm-up is not timed), and two more.
    cv::Mat out;
    for (int warm = 0, tracked = 0; warm < 10 && tracked < 3; ++warm) {
      ImageFrame f;
      f.image = sequence.front();
      if (pipeline.process(f, out).state == DiminishState::Tracking) ++tracked;
      pipeline.waitRelocalization();
    }
    const auto roi = pipeline.placeRoi({0.5f * size.width, 0.6f * size.height}, 0.12 * size.width, 0.3 * size.height);
    if (!roi) throw std::runtime_error("could not place the ROI (no pose or no surface at the image centre)");
    pipeline.setRois({*roi});
    for (bool enabled : {false, true}) {
      pipeline.setEnabled(enabled);
      const RunResult r = drive(pipeline, sequence, at_rate);
      const Percentiles latency = percentiles(r.latency_ms);
      double uploads = 0;
      for (const RenderStats& stats : r.renders) uploads += stats.uploads;
      std::printf("| %s | %s | %s | %.2f / %.2f | %.1f | %zu of %zu | %zu | %zu | %zu | %s |\n", text.c_str(),
                  model_cell.c_str(), enabled ? "diminish" : "passthrough", latency.median, latency.p99,
                  double(r.processed) / r.seconds, r.dropped, r.delivered, r.dropped_tracking, r.diminished, r.lost,
                  enabled ? cv::format("%.2f", uploads / double(std::max<size_t>(1, r.renders.size()))).c_str() : "-");
      std::fflush(stdout);
      if (enabled) stage_rows.push_back({column, r});
    }
  };
  const auto benchSize = [&](const std::string& text, const TexturedModel& model, const std::string& column) {
    benchFrames(text, model, column, std::to_string(model.keyframes.size()), size_t(o.capture_end), frames.size());
  };
  for (const std::string& text : o.sizes) {
    const SizeSpec spec = parseSize(text);
    benchSize(text, resizedModel(captured, spec.size), text);
  }
  // The large models: the captured keyframes, their relocalization features computed first and
  // stored, plus renders between them (denseKeyframes), which carry none. The relocalizer indexes
  // the captured ones only, so a relocalization costs what it does with the small model (it runs
  // off the frame path); everything on the frame path sees every keyframe.
  std::vector<std::pair<int, std::vector<Keyframe>>> dense;
  for (int count : o.keyframes)
    if (count > int(captured.keyframes.size()))
      dense.emplace_back(count, denseKeyframes(captured, count - int(captured.keyframes.size()), renderSettingsFrom(config.render)));
  for (const std::string& text : dense.empty() ? std::vector<std::string>{} : o.keyframe_sizes) {
    const SizeSpec spec = parseSize(text);
    TexturedModel base = resizedModel(captured, spec.size);
    {
      Relocalizer relocalizer(diminishOptionsFrom(config).tracking);
      relocalizer.build(base);
      relocalizer.storeFeatures(base);
    }
    for (const auto& [count, extra] : dense) {
      TexturedModel model = base;
      for (const Keyframe& kf : extra) {
        Keyframe up = kf;
        cv::resize(kf.image, up.image, spec.size, 0, 0, cv::INTER_LINEAR);
        up.intrinsics = kf.intrinsics.resized(spec.size.width, spec.size.height);
        model.keyframes.push_back(std::move(up));
      }
      benchSize(text, model, text + ", " + std::to_string(count) + " kf");
    }
  }
  // A still camera's model: the still frames before the camera moves, captured as a fixed camera
  // would be, then the later still frames diminished.
  if (!(o.still_sizes.size() == 1 && o.still_sizes.front() == "none")) {
    CaptureSession still(*native, config.capture);
    for (int i = 0; i < kStillCaptureEnd; ++i) {
      ImageFrame f;
      f.image = frames[size_t(i)];
      f.sequence = uint64_t(i);
      f.source_index = i;
      still.feed(f);
    }
    if (const std::string why = still.noModelReason(); !why.empty())
      throw std::runtime_error("the still part of the cube sequence: " + why);
    still.finish();
    for (const std::string& text : o.still_sizes) {
      const SizeSpec spec = parseSize(text);
      benchFrames(text, resizedModel(still.model(), spec.size), text + ", still", "1 (still)", kStillCaptureEnd, kStillEnd);
    }
  }
  // The paper's Table 1 layout: 393 fans, 423 keyframes, 640x512, a 2013 laptop GPU.
  std::printf("\n### Per stage (median ms), in the layout of the paper's Table 1\n\n| stage | paper |");
  for (const auto& s : stage_rows) std::printf(" %s |", s.size.c_str());
  std::printf("\n|---|---|");
  for (size_t i = 0; i < stage_rows.size(); ++i) std::printf("---|");
  std::printf("\n");
  const auto row = [&](const char* name, const char* paper, auto pick) {
    std::printf("| %s | %s |", name, paper);
    for (const auto& s : stage_rows) {
      std::vector<double> v;
      for (const DiminishStageTimes& t : s.run.stages) v.push_back(pick(t));
      std::printf(" %.2f |", percentiles(v).median);
    }
    std::printf("\n");
  };
  row("Tracking by synthesis (incl. relocalization on the frame path)", "45.7", [](const DiminishStageTimes& t) { return t.tracking + t.relocalization; });
  // Most frames relocalize nothing: the median is over the frames that took one up.
  std::printf("| Relocalization (worker, off the frame path; median over the relocalizations) | - |");
  for (const auto& s : stage_rows) {
    std::vector<double> v;
    for (const DiminishStageTimes& t : s.run.stages)
      if (t.relocalization_background > 0) v.push_back(t.relocalization_background);
    if (v.empty())
      std::printf(" - |");
    else
      std::printf(" %.2f (%zu) |", percentiles(v).median, v.size());
  }
  std::printf("\n");
  row("Tracking reference: corners of the last IBR (worker, off the frame path)", "-",
      [](const DiminishStageTimes& t) { return t.tracking_reference; });
  row("Color ratio estimation (on the frame path: hand-over to the worker)", "2.3",
      [](const DiminishStageTimes& t) { return t.photometric; });
  row("Color ratio estimation (worker, off the frame path)", "-",
      [](const DiminishStageTimes& t) { return t.photometric_background; });
  row("IBR and synthesis (render + read-back, mask, composite)", "22.2",
      [](const DiminishStageTimes& t) { return t.render + t.mask + t.composite; });
  row("- of which render + read-back (and scaling up)", "-", [](const DiminishStageTimes& t) { return t.render; });
  // The renderer's split (its RenderStats): on an integrated GPU the draw leaves the CPU, the rest
  // stays (docs/performance.md).
  const auto render_row = [&](const char* name, auto pick) {
    std::printf("| %s | - |", name);
    for (const auto& s : stage_rows) {
      std::vector<double> v;
      for (const RenderStats& t : s.run.renders) v.push_back(pick(t));
      std::printf(" %.2f |", percentiles(v).median);
    }
    std::printf("\n");
  };
  render_row("-- camera weights, top-k per fan (CPU)", [](const RenderStats& t) { return t.weights_ms; });
  render_row("-- texture streaming + LUT upload", [](const RenderStats& t) { return t.stream_ms + t.lut_ms; });
  render_row("-- draw calls (llvmpipe: vertex work and binning, in this thread)", [](const RenderStats& t) { return t.draw_ms; });
  render_row("-- read-back (llvmpipe: the fragment work on its threads, then the copy)", [](const RenderStats& t) { return t.readback_ms; });
  render_row("-- cameras the view's top-k lists need (count)", [](const RenderStats& t) { return double(t.selection.needed); });
  row("- of which ROI mask", "-", [](const DiminishStageTimes& t) { return t.mask; });
  row("- of which stale-model check + composite", "-", [](const DiminishStageTimes& t) { return t.composite; });
  row("Data manipulation (undistort, conversions)", "16.5", [](const DiminishStageTimes& t) { return t.undistort; });
  row("Total", "86.7", [](const DiminishStageTimes& t) { return t.total; });
}

}  // namespace

void addBenchRunCommand(CLI::App& bench) {
  auto o = std::make_shared<Options>();
  CLI::App* cmd = bench.add_subcommand("run", "The whole diminish loop on the real ViSP cube frames: latency, throughput, stages");
  cmd->add_option("--frames", o->frames, "Frames per row")->check(CLI::Range(10, 100000))->capture_default_str();
  cmd->add_option("--fps", o->fps, "Rate the camera thread delivers frames at")->check(CLI::Range(1.0, 1000.0))->capture_default_str();
  cmd->add_option("--keyframes", o->keyframes, "Also run with models of this many keyframes (the captured ones plus IBR renders between them along the capture path; none: --keyframes 0)")->capture_default_str();
  cmd->add_option("--keyframe-sizes", o->keyframe_sizes, "Frame sizes of the large-model rows")->capture_default_str();
  cmd->add_option("--still-sizes", o->still_sizes, "Frame sizes of the still-camera rows (a still camera's model of frames 0-11, frames 12-16 played; none: --still-sizes none)")->capture_default_str();
  cmd->add_option("--sizes", o->sizes, "Frame sizes (the real frames upscaled), WIDTHxHEIGHT or WIDTHxHEIGHT@FPS for another rate than --fps")->capture_default_str();
  cmd->callback([o] {
    try {
      runBench(*o);
    } catch (const std::exception& e) {
      std::fprintf(stderr, "diminish: bench run: %s\n", e.what());
      exitCode() = 1;
    }
  });
}

}  // namespace diminish::tool
