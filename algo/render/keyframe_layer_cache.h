// Keyframe images as layers of one GL texture array (OpenGL ES 3.0 guarantees only 16 texture
// units, so cameras are layers, not textures), kept within a memory budget that the cache itself
// accounts (llvmpipe and many board drivers report no memory use). A loader thread fetches,
// undistorts, downscales and converts the images the current pose wants; the render thread
// uploads a bounded number of the prepared ones per frame and never waits for one.
// Private to algo/render (it holds GL objects): outside it, see render/keyframe_images.h.
#pragma once

#include <GLES3/gl3.h>

#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <opencv2/core.hpp>

#include "algo/core/camera_intrinsics.h"
#include "algo/model/textured_model.h"
#include "algo/render/gl_objects.h"
#include "algo/render/keyframe_images.h"

namespace diminish {

struct LayerCacheConfig {
  size_t budget_bytes = size_t{256} << 20;  // colour + depth layers together
  int downscale = 1;                        // layers hold images shrunk by this factor
  bool depth_layers = false;                // a depth map per layer (the visibility test)
  int depth_downscale = 4;                  // depth maps are the image size over this
  bool nearest = false;                     // sample keyframes NEAREST instead of bilinear (cheaper on llvmpipe)
};

class KeyframeLayerCache {
 public:
  // One entry per keyframe: its image size and lens (images with distortion are undistorted to
  // intrinsics.withoutDistortion() before upload). Needs a current GL context; throws
  // std::invalid_argument when the budget cannot hold a single layer.
  KeyframeLayerCache(std::vector<CameraIntrinsics> keyframes, std::shared_ptr<KeyframeImageSource> source,
                     const LayerCacheConfig& config, int max_array_layers);
  ~KeyframeLayerCache();
  KeyframeLayerCache(const KeyframeLayerCache&) = delete;
  KeyframeLayerCache& operator=(const KeyframeLayerCache&) = delete;

  int capacity() const { return capacity_; }
  int layerWidth() const { return layer_width_; }
  int layerHeight() const { return layer_height_; }
  int depthWidth() const { return depth_width_; }
  int depthHeight() const { return depth_height_; }
  size_t bytesPerLayer() const { return bytes_per_layer_; }
  size_t bytesAllocated() const { return bytes_per_layer_ * static_cast<size_t>(capacity_); }
  GLuint colourArray() const { return colour_.get(); }
  GLuint depthArray() const { return depth_.get(); }

  // Per keyframe: 1 when its image is in a layer now.
  const std::vector<uint8_t>& residentMask() const { return resident_; }
  int layerOf(int keyframe) const { return layer_of_[keyframe]; }

  // Replaces the loader's wish list (best first; only the first capacity() entries are
  // fetched). Never waits.
  void request(const std::vector<int>& wanted_best_first);
  // Uploads up to `max_uploads` prepared images into free layers, or in place of the layers whose
  // keyframes the last request wants least (or not at all). Never waits for the loader. Returns
  // the keyframes that became resident by this call.
  const std::vector<int>& upload(int max_uploads);
  // Offline use only (tests, measurements): blocks until the loader has prepared or given up on
  // every fetchable keyframe of the last request.
  void waitForLoader();

  struct Stats {
    int64_t uploads = 0;
    int64_t evictions = 0;
    int64_t load_failures = 0;
    std::string last_failure;
  };
  Stats stats() const;

 private:
  enum class State : uint8_t { Absent, Loading, Ready, Resident, Failed };
  struct Prepared {
    int keyframe;
    int buffer;
  };
  void loaderLoop();
  bool prepare(int keyframe, cv::Mat& out, std::string& why);
  int rankOf(int keyframe) const;  // position in the wish list, or a large number

  std::vector<CameraIntrinsics> keyframes_;
  std::shared_ptr<KeyframeImageSource> source_;
  LayerCacheConfig config_;
  int capacity_ = 0;
  int layer_width_ = 0, layer_height_ = 0, depth_width_ = 0, depth_height_ = 0;
  size_t bytes_per_layer_ = 0;
  gl::Texture colour_, depth_;

  // Render-thread state.
  std::vector<uint8_t> resident_;
  std::vector<int> layer_of_;
  std::vector<int> keyframe_in_;       // per layer, -1 = free
  std::vector<int64_t> last_wanted_;   // per keyframe: request count when last wished for
  std::vector<int> uploaded_now_;

  // Shared with the loader thread (guarded by mutex_).
  mutable std::mutex mutex_;
  std::condition_variable changed_;
  bool stop_ = false;
  std::vector<int> wish_;
  std::vector<int> rank_;  // per keyframe, INT32_MAX when not wished for
  int64_t request_count_ = 0;
  std::vector<State> state_;
  std::vector<Prepared> ready_;
  std::vector<cv::Mat> buffers_;
  std::vector<int> free_buffers_;
  int loading_ = 0;
  Stats stats_;

  // Loader-thread scratch.
  cv::Mat loaded_, undistorted_, resized_;
  std::vector<std::pair<CameraIntrinsics, std::unique_ptr<ImageUndistorter>>> undistorters_;

  std::thread loader_;
};

}  // namespace diminish
