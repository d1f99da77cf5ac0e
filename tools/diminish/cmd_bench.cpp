// diminish bench: benchmarks that print a table. `bench` is a group; each benchmark is one
// subcommand of it: codec here, the others in their own cmd_bench_*.cpp, registered below.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <limits>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "algo/model/image_codec.h"
#include "tools/diminish/commands.h"

namespace diminish::tool {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

struct CodecBenchOptions {
  std::vector<std::string> image_dirs;
  int limit = 20;   // images per directory
  int repeat = 3;   // timings are the best of this many passes
};

std::vector<std::string> defaultImageDirs() {
  // The team's shared data: colour stills, the grey ViSP cube video and the wide grey KITTI frames.
  const std::string data = (fs::path(DIMINISH_SHARED_DIR) / "data").lexically_normal().string() + "/";
  return {data + "templeRing", data + "visp-cube-moving/images", data + "kitti07/image_0"};
}

std::vector<cv::Mat> loadImages(const std::string& dir, int limit) {
  if (!fs::is_directory(dir)) throw std::runtime_error(dir + ": no such directory");
  std::vector<fs::path> files;
  for (const auto& entry : fs::directory_iterator(dir)) {
    const std::string ext = entry.path().extension().string();
    if (ext == ".png" || ext == ".jpg" || ext == ".pgm" || ext == ".ppm") files.push_back(entry.path());
  }
  std::sort(files.begin(), files.end());
  if (limit > 0 && int(files.size()) > limit) files.resize(limit);
  std::vector<cv::Mat> images;
  for (const fs::path& file : files) {
    cv::Mat image = cv::imread(file.string(), cv::IMREAD_UNCHANGED);
    if (image.empty() || image.depth() != CV_8U || (image.channels() != 1 && image.channels() != 3))
      throw std::runtime_error(file.string() + ": not an 8-bit grey or colour image");
    images.push_back(std::move(image));
  }
  if (images.empty()) throw std::runtime_error(dir + ": no .png/.jpg/.pgm/.ppm images");
  return images;
}

std::vector<ImageEncoding> candidateEncodings() {
  return {{ImageFormat::Png, 0},   {ImageFormat::Png, 1},   {ImageFormat::Png, 3},    {ImageFormat::Png, 6},
          {ImageFormat::Png, 9},   {ImageFormat::Webp, 101}, {ImageFormat::Jpeg, 90}, {ImageFormat::Jpeg, 95},
          {ImageFormat::Jpeg, 98}, {ImageFormat::Webp, 90}, {ImageFormat::Webp, 95}};
}

double millisecondsSince(Clock::time_point start) {
  return std::chrono::duration<double, std::milli>(Clock::now() - start).count();
}

void benchImageSet(const std::string& dir, const CodecBenchOptions& options) {
  const std::vector<cv::Mat> images = loadImages(dir, options.limit);
  const cv::Mat& first = images.front();
  std::printf("\n%s: %zu images, %dx%d, %s\n", dir.c_str(), images.size(), first.cols, first.rows,
              first.channels() == 1 ? "grey" : "colour");
  std::printf("| %-13s | %9s | %6s | %9s | %9s | %8s | %7s |\n", "encoding", "mean KiB", "% raw", "encode ms",
              "decode ms", "PSNR dB", "max err");
  std::printf("|---------------|-----------|--------|-----------|-----------|----------|---------|\n");
  for (const ImageEncoding& encoding : candidateEncodings()) {
    std::vector<std::vector<uint8_t>> blobs(images.size());
    double encode_ms = std::numeric_limits<double>::max(), decode_ms = std::numeric_limits<double>::max();
    for (int pass = 0; pass < options.repeat; ++pass) {
      const auto start = Clock::now();
      for (size_t i = 0; i < images.size(); ++i) blobs[i] = encodeImage(images[i], encoding);
      encode_ms = std::min(encode_ms, millisecondsSince(start));
    }
    std::vector<cv::Mat> decoded(images.size());
    for (int pass = 0; pass < options.repeat; ++pass) {
      const auto start = Clock::now();
      for (size_t i = 0; i < images.size(); ++i)
        if (!decodeImage(blobs[i].data(), blobs[i].size(), images[i].channels(), decoded[i]))
          throw std::runtime_error(encoding.label() + " could not decode its own output");
      decode_ms = std::min(decode_ms, millisecondsSince(start));
    }
    double bytes = 0, raw_bytes = 0, min_psnr = std::numeric_limits<double>::infinity(), max_error = 0;
    for (size_t i = 0; i < images.size(); ++i) {
      bytes += double(blobs[i].size());
      raw_bytes += double(images[i].total() * images[i].elemSize());
      max_error = std::max(max_error, cv::norm(images[i], decoded[i], cv::NORM_INF));
      if (max_error > 0) min_psnr = std::min(min_psnr, cv::PSNR(images[i], decoded[i]));
    }
    const double n = double(images.size());
    char psnr[16];
    if (std::isinf(min_psnr)) std::snprintf(psnr, sizeof psnr, "lossless");
    else std::snprintf(psnr, sizeof psnr, "%.1f", min_psnr);
    std::printf("| %-13s | %9.1f | %6.1f | %9.2f | %9.2f | %8s | %7.0f |\n", encoding.label().c_str(),
                bytes / n / 1024.0, 100.0 * bytes / raw_bytes, encode_ms / n, decode_ms / n, psnr, max_error);
  }
}

void addCodecBench(CLI::App& bench) {
  auto options = std::make_shared<CodecBenchOptions>();
  CLI::App* codec = bench.add_subcommand(
      "codec", "Keyframe image encodings: size, encode and decode time (ms per image, one core), worst PSNR");
  codec->add_option("--images", options->image_dirs,
                    "Image directories, one table each (default: templeRing, visp-cube-moving/images and "
                    "kitti07/image_0 of the shared data)");
  codec->add_option("--limit", options->limit, "Images per directory (0 = all)")->check(CLI::NonNegativeNumber);
  codec->add_option("--repeat", options->repeat, "Timed passes; the best is reported")->check(CLI::PositiveNumber);
  codec->callback([options] {
    try {
      cv::setNumThreads(1);  // the store decodes keyframes one per thread, if at all in parallel
      const std::vector<std::string> dirs = options->image_dirs.empty() ? defaultImageDirs() : options->image_dirs;
      std::printf("Keyframe image encodings (OpenCV %s); times are per image, best of %d passes.\n",
                  CV_VERSION, options->repeat);
      for (const std::string& dir : dirs) benchImageSet(dir, *options);
    } catch (const std::exception& e) {
      std::cerr << "diminish: bench codec: " << e.what() << "\n";
      exitCode() = 1;
    }
  });
}

}  // namespace

void addBenchCommand(CLI::App& app) {
  CLI::App* bench = app.add_subcommand("bench", "Benchmarks that print a table");
  bench->require_subcommand(1);
  addCodecBench(*bench);
  addBenchCaptureCommand(*bench);  // cmd_bench_capture.cpp
  addBenchRenderCommand(*bench);   // cmd_bench_render.cpp
  addBenchRunCommand(*bench);      // cmd_bench_run.cpp
  addBenchRelocCommand(*bench);    // cmd_bench_reloc.cpp
}

}  // namespace diminish::tool
