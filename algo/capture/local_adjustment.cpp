#include "algo/capture/local_adjustment.h"

#include <stdexcept>

namespace diminish {

LocalAdjustmentJob::LocalAdjustmentJob(const BundleOptions& options)
    : options_(options), job_([this] { report_ = bundleAdjust(copy_, observations_, options_); }) {}

void LocalAdjustmentJob::start(const TexturedModel& model, const std::vector<Observation>& observations) {
  job_.wait();
  copy_.keyframes.resize(model.keyframes.size());
  for (size_t i = 0; i < model.keyframes.size(); ++i) {
    copy_.keyframes[i].id = model.keyframes[i].id;
    copy_.keyframes[i].intrinsics = model.keyframes[i].intrinsics;
    copy_.keyframes[i].pose = model.keyframes[i].pose;
  }
  copy_.vertices = model.vertices;
  observations_ = observations;
  report_ = {};
  started_ = true;
  job_.start();
}

bool LocalAdjustmentJob::takeUp(TexturedModel& model) {
  if (!started_) throw std::logic_error("LocalAdjustmentJob::takeUp without start");
  job_.wait();
  started_ = false;
  if (!report_.ran || copy_.keyframes.size() > model.keyframes.size() || copy_.vertices.size() > model.vertices.size())
    return false;
  for (size_t i = 0; i < copy_.keyframes.size(); ++i) model.keyframes[i].pose = copy_.keyframes[i].pose;
  for (size_t i = 0; i < copy_.vertices.size(); ++i) model.vertices[i] = copy_.vertices[i];
  return true;
}

}  // namespace diminish
