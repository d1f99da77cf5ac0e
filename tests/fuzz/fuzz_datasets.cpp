// The dataset readers (hal/camera/datasets): NeRF transforms.json, COLMAP text, TUM RGB-D, ViSP
// XML, the intrinsics text file, Middlebury *_par.txt and TUM-format trajectories. The first byte
// picks the reader; for the readers of two files (COLMAP's cameras.txt + images.txt, TUM's
// rgb.txt + groundtruth.txt) a NUL byte separates them. The files are written over a copy of the
// checked-in fixture datasets, so that the images they name exist and a reader gets past them.
#include <filesystem>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "hal/camera/datasets/readers.h"
#include "tests/fuzz/fuzz_support.h"

namespace fs = std::filesystem;
using namespace diminish;

namespace {

const fs::path& datasets() {
  static const fs::path dir = [] {
    const fs::path d = fuzz::scratchDir() / "datasets";
    fs::remove_all(d);
    fs::copy(DIMINISH_DATASET_FIXTURES, d, fs::copy_options::recursive);
    fs::create_directories(d / "middlebury");
    cv::imwrite((d / "middlebury" / "view0001.png").string(), cv::Mat(12, 16, CV_8UC3, cv::Scalar(40, 90, 160)));
    return d;
  }();
  return dir;
}

void write(const fs::path& file, std::string_view bytes) {
  std::ofstream(file, std::ios::binary | std::ios::trunc).write(bytes.data(), std::streamsize(bytes.size()));
}

// Exercises what a caller does with a dataset that was read: the views and their poses.
void use(const Result<hal::Dataset>& dataset) {
  if (!dataset) return;
  size_t posed = 0;
  for (const auto& view : dataset->views) posed += view.ground_truth.has_value();
  (void)posed;
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  (void)datasets();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  const std::string_view text = fuzz::asText(data + 1, size - 1);
  const size_t nul = text.find('\0');
  const std::string_view first = text.substr(0, nul), second = nul == std::string_view::npos ? "" : text.substr(nul + 1);
  const fs::path& d = datasets();
  // The readers' contract is a Failure for bad input, never an exception: one escaping is a finding.
  switch (data[0] % 7) {
      case 0:
        write(d / "nerf_ngp" / "transforms.json", text);
        use(hal::readNerf(d / "nerf_ngp"));
        break;
      case 1:
        write(d / "colmap_models" / "cameras.txt", first);
        write(d / "colmap_models" / "images.txt", second);
        use(hal::readColmapText(d / "colmap_models"));
        break;
      case 2: {
        write(d / "tum" / "rgb.txt", first);
        write(d / "tum" / "groundtruth.txt", second);
        hal::TumOptions options;
        options.intrinsics = *hal::tumFreiburgIntrinsics("fr1");
        use(hal::readTum(d / "tum", options));
        break;
      }
      case 3:
        write(d / "visp" / "camera.xml", text);
        (void)hal::readVispCameraXml(d / "visp" / "camera.xml", {}, {});
        use(hal::readVispSequence(d / "visp" / "images", d / "visp" / "camera.xml"));
        break;
      case 4:
        write(d / "intrinsics.txt", text);
        (void)hal::readIntrinsicsText(d / "intrinsics.txt", cv::Size(640, 480));
        break;
      case 5:
        write(d / "middlebury" / "view_par.txt", text);
        use(hal::readMiddlebury(d / "middlebury" / "view_par.txt"));
        break;
      case 6:
        write(d / "trajectory.txt", text);
        (void)hal::readTrajectory(d / "trajectory.txt");
        break;
    }
  return 0;
}
