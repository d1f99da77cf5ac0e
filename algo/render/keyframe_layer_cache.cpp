#include "algo/render/keyframe_layer_cache.h"

#include <algorithm>
#include <climits>
#include <stdexcept>

#include <opencv2/imgproc.hpp>

namespace diminish {

namespace {
constexpr int kPreparedBuffers = 8;  // images the loader may have ready ahead of the uploads
constexpr int kNotWanted = INT_MAX;
}  // namespace

bool ModelKeyframeImages::load(size_t index, cv::Mat& image, std::string& why) {
  if (index >= model_.keyframes.size()) {
    why = "keyframe " + std::to_string(index) + " does not exist";
    return false;
  }
  const cv::Mat& stored = model_.keyframes[index].image;
  if (stored.empty() || stored.depth() != CV_8U || (stored.channels() != 1 && stored.channels() != 3)) {
    why = "keyframe " + std::to_string(index) + " has no 8-bit grey or BGR image";
    return false;
  }
  image = stored;
  return true;
}

KeyframeLayerCache::KeyframeLayerCache(std::vector<CameraIntrinsics> keyframes, std::shared_ptr<KeyframeImageSource> source,
                                       const LayerCacheConfig& config, int max_array_layers)
    : keyframes_(std::move(keyframes)), source_(std::move(source)), config_(config) {
  if (config_.downscale < 1 || config_.depth_downscale < 1) throw std::invalid_argument("texture downscale factors must be >= 1");
  int max_w = 1, max_h = 1;
  for (const CameraIntrinsics& k : keyframes_) max_w = std::max(max_w, k.width), max_h = std::max(max_h, k.height);
  layer_width_ = (max_w + config_.downscale - 1) / config_.downscale;
  layer_height_ = (max_h + config_.downscale - 1) / config_.downscale;
  if (config_.depth_layers) {
    depth_width_ = std::max(1, (max_w + config_.depth_downscale - 1) / config_.depth_downscale);
    depth_height_ = std::max(1, (max_h + config_.depth_downscale - 1) / config_.depth_downscale);
  }
  bytes_per_layer_ = size_t{4} * layer_width_ * layer_height_ + size_t{4} * depth_width_ * depth_height_;
  const size_t fits = config_.budget_bytes / bytes_per_layer_;
  if (fits < 1)
    throw std::invalid_argument("the texture budget (" + std::to_string(config_.budget_bytes >> 20) + " MiB) cannot hold one " +
                                std::to_string(layer_width_) + "x" + std::to_string(layer_height_) + " keyframe layer");
  capacity_ = static_cast<int>(std::min<size_t>({fits, keyframes_.size(), static_cast<size_t>(max_array_layers)}));
  capacity_ = std::max(capacity_, 1);

  colour_ = gl::newTexture();
  glBindTexture(GL_TEXTURE_2D_ARRAY, colour_.get());
  glTexStorage3D(GL_TEXTURE_2D_ARRAY, 1, GL_RGBA8, layer_width_, layer_height_, capacity_);
  const GLint filter = config_.nearest ? GL_NEAREST : GL_LINEAR;
  glTexParameteri(GL_TEXTURE_2D_ARRAY, GL_TEXTURE_MIN_FILTER, filter);
  glTexParameteri(GL_TEXTURE_2D_ARRAY, GL_TEXTURE_MAG_FILTER, filter);
  glTexParameteri(GL_TEXTURE_2D_ARRAY, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
  glTexParameteri(GL_TEXTURE_2D_ARRAY, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
  if (config_.depth_layers) {
    depth_ = gl::newTexture();
    glBindTexture(GL_TEXTURE_2D_ARRAY, depth_.get());
    glTexStorage3D(GL_TEXTURE_2D_ARRAY, 1, GL_DEPTH_COMPONENT32F, depth_width_, depth_height_, capacity_);
    glTexParameteri(GL_TEXTURE_2D_ARRAY, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
    glTexParameteri(GL_TEXTURE_2D_ARRAY, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
    glTexParameteri(GL_TEXTURE_2D_ARRAY, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
    glTexParameteri(GL_TEXTURE_2D_ARRAY, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
    glTexParameteri(GL_TEXTURE_2D_ARRAY, GL_TEXTURE_COMPARE_MODE, GL_NONE);
  }
  glBindTexture(GL_TEXTURE_2D_ARRAY, 0);
  gl::check("allocating the keyframe texture arrays");

  const size_t m = keyframes_.size();
  resident_.assign(m, 0);
  layer_of_.assign(m, -1);
  keyframe_in_.assign(capacity_, -1);
  last_wanted_.assign(m, -1);
  rank_.assign(m, kNotWanted);
  state_.assign(m, State::Absent);
  buffers_.resize(kPreparedBuffers);
  for (int b = kPreparedBuffers - 1; b >= 0; --b) free_buffers_.push_back(b);
  loader_ = std::thread([this] { loaderLoop(); });
}

KeyframeLayerCache::~KeyframeLayerCache() {
  {
    std::lock_guard lock(mutex_);
    stop_ = true;
  }
  changed_.notify_all();
  loader_.join();
}

int KeyframeLayerCache::rankOf(int keyframe) const { return rank_[keyframe]; }

void KeyframeLayerCache::request(const std::vector<int>& wanted_best_first) {
  {
    std::lock_guard lock(mutex_);
    ++request_count_;
    for (int k : wish_) rank_[k] = kNotWanted;
    wish_.clear();
    for (int k : wanted_best_first) {
      if (k < 0 || k >= static_cast<int>(keyframes_.size()) || rank_[k] != kNotWanted) continue;
      if (static_cast<int>(wish_.size()) >= capacity_) break;  // more than fits is never fetched
      rank_[k] = static_cast<int>(wish_.size());
      wish_.push_back(k);
      last_wanted_[k] = request_count_;
    }
  }
  changed_.notify_all();
}

void KeyframeLayerCache::loaderLoop() {
  std::unique_lock lock(mutex_);
  while (true) {
    int next = -1;
    changed_.wait(lock, [&] {
      if (stop_) return true;
      if (free_buffers_.empty()) return false;
      for (int k : wish_)
        if (state_[k] == State::Absent) {
          next = k;
          return true;
        }
      return false;
    });
    if (stop_) return;
    const int buffer = free_buffers_.back();
    free_buffers_.pop_back();
    state_[next] = State::Loading;
    ++loading_;
    lock.unlock();
    std::string why;
    const bool ok = prepare(next, buffers_[buffer], why);
    lock.lock();
    --loading_;
    if (ok) {
      state_[next] = State::Ready;
      ready_.push_back({next, buffer});
    } else {
      state_[next] = State::Failed;
      free_buffers_.push_back(buffer);
      ++stats_.load_failures;
      stats_.last_failure = why;
    }
    changed_.notify_all();
  }
}

// Loader thread: source image -> undistorted -> layer size -> RGBA in `out`.
bool KeyframeLayerCache::prepare(int keyframe, cv::Mat& out, std::string& why) {
  try {
    if (!source_->load(static_cast<size_t>(keyframe), loaded_, why)) return false;
    const CameraIntrinsics& in = keyframes_[keyframe];
    if (loaded_.cols != in.width || loaded_.rows != in.height) {
      why = "keyframe " + std::to_string(keyframe) + " image is " + std::to_string(loaded_.cols) + "x" +
            std::to_string(loaded_.rows) + " but its intrinsics say " + std::to_string(in.width) + "x" + std::to_string(in.height);
      return false;
    }
    const cv::Mat* image = &loaded_;
    if (in.hasDistortion()) {
      auto it = std::find_if(undistorters_.begin(), undistorters_.end(), [&](const auto& u) { return u.first == in; });
      if (it == undistorters_.end()) {
        undistorters_.emplace_back(in, std::make_unique<ImageUndistorter>(in));
        it = std::prev(undistorters_.end());
      }
      it->second->undistort(loaded_, undistorted_);
      image = &undistorted_;
    }
    if (image->cols != layer_width_ || image->rows != layer_height_) {
      const bool shrinking = image->cols > layer_width_ || image->rows > layer_height_;
      cv::resize(*image, resized_, cv::Size(layer_width_, layer_height_), 0, 0, shrinking ? cv::INTER_AREA : cv::INTER_LINEAR);
      image = &resized_;
    }
    out.create(layer_height_, layer_width_, CV_8UC4);
    cv::cvtColor(*image, out, image->channels() == 1 ? cv::COLOR_GRAY2RGBA : cv::COLOR_BGR2RGBA);
    return true;
  } catch (const std::exception& e) {
    why = "keyframe " + std::to_string(keyframe) + ": " + e.what();
    return false;
  }
}

const std::vector<int>& KeyframeLayerCache::upload(int max_uploads) {
  uploaded_now_.clear();
  std::lock_guard lock(mutex_);
  // Best-ranked prepared images first.
  std::sort(ready_.begin(), ready_.end(), [&](const Prepared& a, const Prepared& b) { return rankOf(a.keyframe) < rankOf(b.keyframe); });
  size_t taken = 0;
  for (; taken < ready_.size() && static_cast<int>(uploaded_now_.size()) < max_uploads; ++taken) {
    const Prepared item = ready_[taken];
    const int rank = rankOf(item.keyframe);
    // A free layer, else the layer whose keyframe is wanted least (then least recently).
    int layer = -1;
    for (int l = 0; l < capacity_ && layer < 0; ++l)
      if (keyframe_in_[l] < 0) layer = l;
    if (layer < 0) {
      int worst_rank = -1;
      int64_t oldest = INT64_MAX;
      for (int l = 0; l < capacity_; ++l) {
        const int k = keyframe_in_[l];
        const int r = rankOf(k);
        if (r > worst_rank || (r == worst_rank && last_wanted_[k] < oldest)) {
          worst_rank = r;
          oldest = last_wanted_[k];
          layer = l;
        }
      }
      if (worst_rank <= rank) layer = -1;  // every resident keyframe is wanted more: keep them
    }
    if (layer < 0) {
      state_[item.keyframe] = State::Absent;  // not placed; fetched again if wanted again
      free_buffers_.push_back(item.buffer);
      continue;
    }
    if (const int old = keyframe_in_[layer]; old >= 0) {
      resident_[old] = 0;
      layer_of_[old] = -1;
      state_[old] = State::Absent;
      ++stats_.evictions;
    }
    const cv::Mat& pixels = buffers_[item.buffer];
    glBindTexture(GL_TEXTURE_2D_ARRAY, colour_.get());
    glPixelStorei(GL_UNPACK_ALIGNMENT, 4);
    glTexSubImage3D(GL_TEXTURE_2D_ARRAY, 0, 0, 0, layer, layer_width_, layer_height_, 1, GL_RGBA, GL_UNSIGNED_BYTE, pixels.data);
    keyframe_in_[layer] = item.keyframe;
    layer_of_[item.keyframe] = layer;
    resident_[item.keyframe] = 1;
    state_[item.keyframe] = State::Resident;
    free_buffers_.push_back(item.buffer);
    uploaded_now_.push_back(item.keyframe);
    ++stats_.uploads;
  }
  ready_.erase(ready_.begin(), ready_.begin() + static_cast<std::ptrdiff_t>(taken));
  glBindTexture(GL_TEXTURE_2D_ARRAY, 0);
  changed_.notify_all();
  return uploaded_now_;
}

void KeyframeLayerCache::waitForLoader() {
  std::unique_lock lock(mutex_);
  changed_.wait(lock, [&] {
    if (loading_ > 0) return false;
    if (!ready_.empty()) return true;  // something to upload first
    for (int k : wish_)
      if (state_[k] == State::Absent) return false;
    return true;
  });
}

KeyframeLayerCache::Stats KeyframeLayerCache::stats() const {
  std::lock_guard lock(mutex_);
  return stats_;
}

}  // namespace diminish
