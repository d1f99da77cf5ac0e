// `diminish bench render`: the image-based renderer's cost per stage on synthetic models
// (about 400 fans, M posed keyframes), its ratio to a flat-shaded draw of the same mesh measured in
// the same run, the weight update against M, and the quality of the options on held-out views of
// a synthetic scene with known ground truth. docs/rendering.md holds a run's tables.
#include <malloc.h>

#include <algorithm>
#include <chrono>
#include <cstdio>

#include <sstream>

#include <opencv2/imgproc.hpp>

#include "algo/render/ibr_renderer.h"
#include "algo/render/synthetic_model.h"
#include "hal/gpu/gpu_context.h"
#include "tools/diminish/commands.h"
#include "tools/diminish/run_support.h"

namespace diminish::tool {

namespace {

struct Percentiles {
  double median = 0, p99 = 0;
};
Percentiles percentiles(std::vector<double> v) {
  if (v.empty()) return {};
  std::sort(v.begin(), v.end());
  return {v[v.size() / 2], v[std::min(v.size() - 1, v.size() * 99 / 100)]};
}
std::string cell(const Percentiles& p) {
  char text[48];
  std::snprintf(text, sizeof text, "%.2f / %.2f", p.median, p.p99);
  return text;
}

// The bench path: a slow sweep over the cap (about 1 cm and 0.3 degrees per frame at 30 Hz).
WorldToCamera pathPose(int frame) {
  return synthetic::capPose(2.2 + 0.2 * std::sin(frame * 0.02), 20 + 10 * std::sin(frame * 0.013), frame * 0.5);
}

struct Options {
  int frames = 300;
  std::vector<std::string> sizes = {"640x480", "1280x720"};
  std::vector<int> cameras = {100, 423, 2000};
  int grid = 20;
  bool skip_quality = false;
};

CameraIntrinsics viewOf(const std::string& size) {
  int w = 0, h = 0;
  if (std::sscanf(size.c_str(), "%dx%d", &w, &h) != 2 || w < 16 || h < 16 || w > 8192 || h > 8192)
    throw std::invalid_argument("--sizes: '" + size + "' is not WIDTHxHEIGHT");
  return CameraIntrinsics::pinhole(w, h, 0.8 * w, 0.8 * w, (w - 1) / 2.0, (h - 1) / 2.0);
}

synthetic::Scene speedScene(int cameras, const CameraIntrinsics& view, int grid) {
  synthetic::HeightFieldOptions o;
  o.grid = grid;
  o.cameras = cameras;
  o.image_width = view.width;
  o.image_height = view.height;
  o.focal = view.fx;
  o.distinct_images = 8;  // pixels do not change the cost; memory for M distinct images would
  o.seed = 1;
  return synthetic::makeHeightField(o);
}

struct Row {
  std::string label;
  Percentiles weights, lut, draw, readback, total, floor_total;
  double uploads_per_frame = 0;
  double texture_mib = 0, budget_mib = 0, framebuffer_mib = 0;
  int layers = 0;
};

// Renders `frames` frames along the path with `settings` (stage times after glFinish), and the
// flat floor along the same path in the same run.
Row measure(IbrRenderer& renderer, const CameraIntrinsics& view, RenderSettings settings, int frames) {
  settings.finish_stages = true;
  renderer.setSettings(settings);
  renderer.prefetch(pathPose(0), view);
  IbrFrame frame;
  for (int i = 0; i < 20; ++i) renderer.render(pathPose(i), view, frame);  // warm up: shaders, targets
  std::vector<double> weights, lut, draw, readback, total, floor_total;
  int uploads = 0;
  for (int i = 0; i < frames; ++i) {
    renderer.render(pathPose(i), view, frame);
    const RenderStats& s = renderer.stats();
    weights.push_back(s.weights_ms);
    lut.push_back(s.lut_ms);
    draw.push_back(s.draw_ms);
    readback.push_back(s.readback_ms);
    total.push_back(s.draw_ms + s.readback_ms);
    uploads += s.uploads;
    renderer.renderFlat(pathPose(i), view, frame);
    floor_total.push_back(renderer.stats().draw_ms + renderer.stats().readback_ms);
  }
  Row row;
  row.weights = percentiles(weights);
  row.lut = percentiles(lut);
  row.draw = percentiles(draw);
  row.readback = percentiles(readback);
  row.total = percentiles(total);
  row.floor_total = percentiles(floor_total);
  row.uploads_per_frame = static_cast<double>(uploads) / frames;
  row.texture_mib = renderer.textureBytes() / 1048576.0;
  row.budget_mib = settings.texture_budget_bytes / 1048576.0;
  row.framebuffer_mib = renderer.framebufferBytes() / 1048576.0;
  row.layers = renderer.textureLayers();
  return row;
}

void printStageTable(const std::vector<Row>& rows) {
  std::printf("| view, M | weights | LUT upload | draw | read-back | draw + read-back | flat floor | ratio | uploads/frame | textures MiB (budget) | layers |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|---|---|\n");
  for (const Row& r : rows)
    std::printf("| %s | %s | %s | %s | %s | %s | %s | %.2f | %.2f | %.0f (%.0f) | %d |\n", r.label.c_str(), cell(r.weights).c_str(),
                cell(r.lut).c_str(), cell(r.draw).c_str(), cell(r.readback).c_str(), cell(r.total).c_str(),
                cell(r.floor_total).c_str(), r.total.median / r.floor_total.median, r.uploads_per_frame, r.texture_mib, r.budget_mib,
                r.layers);
}

// The weight update alone against M: the renderer's search (tree, cached lists, budget N/8) and
// the exhaustive one, and how often the search's top-k set is the exhaustive one.
void weightTable(const Options& options, const RenderSettings& base) {
  std::printf("\n### Weight update against M (k = %d, %d fans, %d frames along the path)\n\n", base.k, options.grid * options.grid,
              options.frames);
  std::printf("| M | search: median / p99 ms | exhaustive: median / p99 ms | cameras weighed per fan | tree searches per frame | top-k set exact |\n");
  std::printf("|---|---|---|---|---|---|\n");
  for (int m : options.cameras) {
    synthetic::HeightFieldOptions o;
    o.grid = options.grid;
    o.cameras = m;
    o.render_images = false;
    o.seed = 1;
    const synthetic::Scene scene = synthetic::makeHeightField(o);
    std::vector<SelectorCamera> cameras;
    for (const Keyframe& kf : scene.model.keyframes) cameras.push_back({kf.pose, kf.intrinsics});
    FanCameraSelector live(scene.model.vertices, scene.model.fans, cameras);
    FanCameraSelector exhaustive(scene.model.vertices, scene.model.fans, cameras);
    const CameraIntrinsics view = viewOf("640x480");
    SelectionConfig config{base.k, base.weights, false, std::max(8, live.fanCount() / 8)};
    SelectionConfig full{base.k, base.weights, true, 0};
    std::vector<double> live_ms, full_ms;
    double weighed = 0, searches = 0;
    int fans = 0, exact = 0;
    FanCameraTable a, b;
    for (int i = -20; i < options.frames; ++i) {
      const auto t0 = std::chrono::steady_clock::now();
      live.select(pathPose(i), view, config, nullptr, a);
      const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
      if (i < 0) continue;
      live_ms.push_back(ms);
      weighed += live.stats().weights_per_fan;
      searches += live.stats().searches;
      if (i % 5) continue;
      const auto t1 = std::chrono::steady_clock::now();
      exhaustive.select(pathPose(i), view, full, nullptr, b);
      full_ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t1).count());
      const CameraSetAgreement agreement = compareCameraSets(a, b);
      fans += agreement.fans;
      exact += agreement.same;
    }
    std::printf("| %d | %s | %s | %.1f | %.1f | %.2f%% |\n", m, cell(percentiles(live_ms)).c_str(), cell(percentiles(full_ms)).c_str(),
                weighed / options.frames, searches / options.frames, 100.0 * exact / std::max(1, fans));
  }
}

// Quality on held-out views of a consistent synthetic scene (every keyframe rendered at its own
// pose, no per-camera tint): PSNR against the ground-truth render over the pixels both cover,
// and the fraction of the ground truth's pixels the IBR covers.
void qualityTable(IbrRenderer& renderer, const RenderSettings& base) {
  synthetic::HeightFieldOptions o;
  o.grid = 20;
  o.cameras = 60;
  o.image_width = 320;
  o.image_height = 240;
  o.per_camera_gain = false;
  o.seed = 2;
  const synthetic::Scene scene = synthetic::makeHeightField(o);
  const CameraIntrinsics view = synthetic::heightFieldIntrinsics(o);
  std::vector<WorldToCamera> held_out;
  for (int i = 0; i < 8; ++i) held_out.push_back(synthetic::capPose(2.4, 8 + 4 * i, 45.0 * i + 10));
  renderer.setModel(scene.model);
  std::vector<cv::Mat> truth;
  for (const WorldToCamera& pose : held_out) truth.push_back(synthetic::renderMesh(scene.model.vertices, scene.model.triangles, scene.colour, pose, view));
  std::printf("\n### Quality on held-out views (synthetic height field, M = 60, 320x240, 8 views)\n\n");
  std::printf("| k | blend | weights | visibility | textures | PSNR dB (covered) | coverage |\n|---|---|---|---|---|---|---|\n");
  const auto row = [&](RenderSettings s, std::string textures) {
    double sse = 0, count = 0, covered = 0, truth_pixels = 0;
    for (size_t v = 0; v < held_out.size(); ++v) {
      const RenderedView r = renderModelAtPose(renderer, held_out[v], view, s);
      cv::Mat grey_truth, has_truth;
      cv::cvtColor(truth[v], grey_truth, cv::COLOR_BGR2GRAY);
      has_truth = grey_truth > 0;
      cv::Mat both = r.coverage & has_truth;
      cv::Mat diff;
      cv::absdiff(r.colour, truth[v], diff);
      diff.convertTo(diff, CV_64F);
      diff = diff.mul(diff);
      diff.setTo(0, ~both);
      const cv::Scalar sum = cv::sum(diff);
      sse += sum[0] + sum[1] + sum[2];
      count += 3.0 * cv::countNonZero(both);
      covered += cv::countNonZero(both);
      truth_pixels += cv::countNonZero(has_truth);
    }
    const double psnr = 10 * std::log10(255.0 * 255.0 / std::max(1e-12, sse / std::max(1.0, count)));
    std::printf("| %d | %s | %s | %s | %s | %.2f | %.3f |\n", s.k, blendModeName(s.blend).c_str(), weightingName(s.weights.weighting).c_str(),
                s.visibility ? "on" : "off", textures.c_str(), psnr, covered / std::max(1.0, truth_pixels));
  };
  for (int k = 1; k <= 3; ++k)
    for (BlendMode mode : {BlendMode::Fans, BlendMode::SinglePass})
      for (bool visibility : {false, true}) {
        RenderSettings s = base;
        s.k = k, s.blend = mode, s.visibility = visibility;
        s.texture_downscale = 1;
        row(s, "full");
      }
  for (int k = 2; k <= 3; ++k) {  // the other weighting (k = 1 has one camera: no difference)
    RenderSettings s = base;
    s.k = k;
    s.weights.weighting = base.weights.weighting == Weighting::Paper ? Weighting::Relative : Weighting::Paper;
    row(s, "full");
  }
  for (int downscale : {2, 4}) {
    RenderSettings s = base;
    s.texture_downscale = downscale;
    row(s, downscale == 2 ? "1/2 size" : "1/4 size");
  }
  RenderSettings s = base;
  s.nearest_texels = true;
  row(s, "nearest");
}

// The ghosting the visibility test removes: the occluder scene (a red square floating over a
// background, three keyframes) from views around the zenith, against the ground truth.
void ghostingTable(IbrRenderer& renderer, const RenderSettings& base) {
  const synthetic::Scene scene = synthetic::makeOccluderScene();
  renderer.setModel(scene.model);
  const CameraIntrinsics view = scene.model.keyframes[0].intrinsics;
  std::printf("\n### Ghosting (synthetic occluder scene: 3 keyframes, 5 views near the zenith)\n\n");
  std::printf("| k | weights | visibility | PSNR dB (covered) | coverage |\n|---|---|---|---|---|\n");
  const Weighting other = base.weights.weighting == Weighting::Paper ? Weighting::Relative : Weighting::Paper;
  for (Weighting weighting : {base.weights.weighting, other}) {
    for (int k = weighting == other ? 2 : 1; k <= 3; ++k) {
      for (bool visibility : {false, true}) {
        double sse = 0, count = 0, covered = 0, truth_pixels = 0;
        for (int v = 0; v < 5; ++v) {
          const WorldToCamera pose = synthetic::lookAt({0.15 * (v - 2), 0.1 * (v % 2), 2.6}, {0, 0, 0});
          const cv::Mat truth = synthetic::renderMesh(scene.model.vertices, scene.model.triangles, scene.colour, pose, view);
          RenderSettings s = base;
          s.k = k, s.visibility = visibility, s.weights.weighting = weighting;
          const RenderedView r = renderModelAtPose(renderer, pose, view, s);
          cv::Mat grey;
          cv::cvtColor(truth, grey, cv::COLOR_BGR2GRAY);
          const cv::Mat has_truth = grey > 0;
          const cv::Mat both = r.coverage & has_truth;
          cv::Mat diff;
          cv::absdiff(r.colour, truth, diff);
          diff.convertTo(diff, CV_64F);
          diff = diff.mul(diff);
          diff.setTo(0, ~both);
          const cv::Scalar sum = cv::sum(diff);
          sse += sum[0] + sum[1] + sum[2];
          count += 3.0 * cv::countNonZero(both);
          covered += cv::countNonZero(both);
          truth_pixels += cv::countNonZero(has_truth);
        }
        std::printf("| %d | %s | %s | %.2f | %.3f |\n", k, weightingName(weighting).c_str(), visibility ? "on" : "off",
                    10 * std::log10(255.0 * 255.0 / std::max(1e-12, sse / std::max(1.0, count))), covered / std::max(1.0, truth_pixels));
      }
    }
  }
}

void runBench(const Options& options) {
  mallopt(M_MMAP_THRESHOLD, 256 << 20);  // keep big buffers off mmap: no page faults per frame
  mallopt(M_TRIM_THRESHOLD, 1 << 30);
  hal::GpuContextOptions gpu;
  gpu.platform = hal::gpuPlatformFromName(settings().gpu.platform).value_or(hal::GpuPlatform::Auto);
  gpu.drm_node = settings().gpu.drm_node;
  Result<std::unique_ptr<hal::GpuContext>> created = hal::GpuContext::create(gpu);
  if (!created) throw std::runtime_error(created.error());
  const hal::GpuContextInfo& info = (*created)->info();
  const RenderSettings base = renderSettingsFrom(settings().render);
  std::printf("## diminish bench render\n\nGPU: %s | %s (EGL %s, %s)\n", info.gl_renderer.c_str(), info.gl_version.c_str(),
              std::string(hal::gpuPlatformName(info.platform)).c_str(), info.device.c_str());
  std::printf("Settings: k = %d, blend %s, %s weights, visibility %s, depth pre-pass, texture budget %zu MiB; %d frames per row\n"
              "along a slow sweep; stage times in ms as median / p99, after glFinish; ratio = draw + read-back over the flat floor's.\n",
              base.k, blendModeName(base.blend).c_str(), weightingName(base.weights.weighting).c_str(), base.visibility ? "on" : "off",
              base.texture_budget_bytes >> 20, options.frames);

  IbrRenderer renderer;
  std::printf("\n### Stages (k = %d, %s, %d fans)\n\n", base.k, blendModeName(base.blend).c_str(), options.grid * options.grid);
  std::vector<Row> rows;
  for (const std::string& size : options.sizes) {
    const CameraIntrinsics view = viewOf(size);
    for (int m : options.cameras) {
      const synthetic::Scene scene = speedScene(m, view, options.grid);
      renderer.setModel(scene.model);
      Row row = measure(renderer, view, base, options.frames);
      row.label = size + ", " + std::to_string(m);
      rows.push_back(row);
      std::fflush(stdout);
    }
  }
  printStageTable(rows);

  // Options at 640x480, M = 423: blend modes, visibility, texture and read-back sizes, PBOs.
  {
    const CameraIntrinsics view = viewOf("640x480");
    const synthetic::Scene scene = speedScene(423, view, options.grid);
    renderer.setModel(scene.model);
    std::printf("\n### Options (640x480, M = 423)\n\n");
    std::vector<Row> option_rows;
    const auto add = [&](const std::string& label, RenderSettings s) {
      Row row = measure(renderer, view, s, options.frames);
      row.label = label;
      option_rows.push_back(row);
    };
    for (BlendMode mode : {BlendMode::Fans, BlendMode::SinglePass})
      for (int k = 1; k <= 3; ++k) {
        RenderSettings s = base;
        s.blend = mode, s.k = k;
        add(blendModeName(mode) + ", k = " + std::to_string(k), s);
      }
    RenderSettings s = base;
    s.visibility = true;
    add("visibility on", s);
    s = base;
    s.texture_downscale = 2;
    add("textures 1/2", s);
    s = base;
    s.nearest_texels = true;
    add("nearest texels", s);
    s = base;
    s.readback_downscale = 2;
    add("read-back 1/2 (quarter size)", s);
    s = base;
    s.readback_pbo = true;
    add("PBO read-back", s);
    s = base;
    s.allow_float_targets = false;
    add("RGBA8 targets (no float)", s);
    printStageTable(option_rows);
  }
  weightTable(options, base);
  if (!options.skip_quality) {
    qualityTable(renderer, base);
    ghostingTable(renderer, base);
  }
}

}  // namespace

void addBenchRenderCommand(CLI::App& bench) {
  auto options = std::make_shared<Options>();
  CLI::App* render = bench.add_subcommand("render", "The GPU image-based renderer: stage costs, weight update against M, quality");
  render->add_option("--frames", options->frames, "Frames per measured row (>= 300 for the documented p99)")->check(CLI::Range(10, 100000));
  render->add_option("--sizes", options->sizes, "Render sizes WIDTHxHEIGHT")->delimiter(',');
  render->add_option("--cameras", options->cameras, "Keyframe counts M")->delimiter(',')->check(CLI::Range(1, 100000));
  render->add_option("--grid", options->grid, "Mesh vertices per side (fans = grid^2)")->check(CLI::Range(3, 200));
  render->add_flag("--skip-quality", options->skip_quality, "Leave out the held-out quality table");
  render->callback([options] {
    try {
      runBench(*options);
    } catch (const std::exception& e) {
      std::fprintf(stderr, "diminish: bench render: %s\n", e.what());
      exitCode() = 1;
    }
  });
}

}  // namespace diminish::tool
