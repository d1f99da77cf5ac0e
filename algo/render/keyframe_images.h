// Where the IBR renderer's keyframe pixels come from: the public half of the keyframe cache
// (render/keyframe_layer_cache.h, which holds GL objects, is private to algo/render).
#pragma once

#include <cstddef>
#include <string>

#include <opencv2/core.hpp>

#include "algo/model/textured_model.h"

namespace diminish {

// Where keyframe pixels come from. load() runs on the cache's loader thread.
class KeyframeImageSource {
 public:
  virtual ~KeyframeImageSource() = default;
  // Sets `image` to keyframe `index` (8-bit grey or BGR). False, with `why`, when it cannot.
  virtual bool load(size_t index, cv::Mat& image, std::string& why) = 0;
};

// The images a TexturedModel holds in memory (shared, not copied). The model must outlive it.
class ModelKeyframeImages : public KeyframeImageSource {
 public:
  explicit ModelKeyframeImages(const TexturedModel& model) : model_(model) {}
  bool load(size_t index, cv::Mat& image, std::string& why) override;

 private:
  const TexturedModel& model_;
};

}  // namespace diminish
