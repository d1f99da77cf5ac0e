// Writes the seeds that the current code must make itself: the model file fuzzer's
// (corpus/fuzz_model_file/tiny.t3dm: the current format with every table holding a little, small
// enough for the fuzzer to mutate quickly) and the stored calibration's
// (corpus/fuzz_calibration_json/640x480.json). `fuzz_make_seeds CORPUS_DIR`.
#include <cstdio>
#include <filesystem>

#include <opencv2/core.hpp>

#include <fstream>

#include "algo/calib/calibration_store.h"
#include "algo/model/model_store.h"

using namespace diminish;

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s CORPUS_DIR\n", argv[0]);
    return 2;
  }
  const std::filesystem::path corpus = argv[1];
  const std::filesystem::path model_seed = corpus / "fuzz_model_file" / "tiny.t3dm";
  std::filesystem::create_directories(model_seed.parent_path());
  std::filesystem::remove(model_seed);
  ModelMetadata metadata;
  metadata.camera_identity = "fuzz-seed";
  metadata.created_utc = "2026-12-21T00:00:00Z";
  metadata.software_version = "seed";
  ModelStore store = ModelStore::create(model_seed.string(), metadata);
  for (int i = 0; i < 2; ++i) {
    Keyframe k;
    k.intrinsics.width = 8;
    k.intrinsics.height = 6;
    k.intrinsics.fx = k.intrinsics.fy = 8;
    k.intrinsics.cx = 3.5;
    k.intrinsics.cy = 2.5;
    k.timestamp_ns = i * 1000;
    k.image = cv::Mat(6, 8, i == 0 ? CV_8UC3 : CV_8UC1);
    cv::randu(k.image, 0, 255);
    k.features.kind = "sift";
    k.features.pixels = {{1, 1}, {4, 3}};
    k.features.points = {{0, 0, 2}, {0.5f, 0.2f, 2}};
    k.features.descriptors = cv::Mat(2, 128, CV_32F, cv::Scalar(0.25));
    store.appendKeyframe(k);
  }
  store.writeGeometry({{0, 0, 2}, {1, 0, 2}, {0, 1, 2}, {1, 1, 2.5f}}, {{0, 1, 2}, {1, 3, 2}});
  store.writeColourRatios({{1, 1, 1}, {1.1f, 1, 0.9f}, {1, 1, 1}, {1, 1, 1}});
  store.writeSceneUp(Eigen::Vector3d(0, -1, 0));
  Roi roi;
  roi.base_centre = {0.5, 0.5, 2};
  roi.axis = {0, -1, 0};
  roi.radius = 0.1;
  roi.height = 0.2;
  store.writeRois({roi});

  calib::StoredCalibration c;
  c.id = "fuzz-seed/640x480@2026-12-21T00:00:00Z";
  c.camera_identity = "fuzz-seed";
  c.mode.width = 640;
  c.mode.height = 480;
  c.intrinsics.width = 640;
  c.intrinsics.height = 480;
  c.intrinsics.fx = c.intrinsics.fy = 600;
  c.intrinsics.cx = 319.5;
  c.intrinsics.cy = 239.5;
  c.intrinsics.distortion = {-0.1, 0.02, 0.001, -0.001, 0, 0, 0, 0};
  c.created_utc = "2026-12-21T00:00:00Z";
  c.software_version = "seed";
  c.pattern = "chessboard 9x6 25mm";
  c.rms_px = 0.3;
  c.verdict = calib::Verdict::Good;
  c.views = 20;
  c.points = 1080;
  c.coverage = 0.8;
  c.tilt_spread_deg = 40;
  c.dropped_views = {"view7.png"};
  const std::filesystem::path calibration_seed = corpus / "fuzz_calibration_json" / "640x480.json";
  std::filesystem::create_directories(calibration_seed.parent_path());
  std::ofstream(calibration_seed) << calib::calibrationToJson(c);
  return 0;
}
