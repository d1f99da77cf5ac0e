#include "algo/core/background_job.h"

#include <utility>

namespace diminish {

BackgroundJob::BackgroundJob(std::function<void()> job) : job_(std::move(job)) {
  thread_ = std::thread([this] { loop(); });
}

BackgroundJob::~BackgroundJob() {
  {
    std::unique_lock lock(mutex_);
    done_.wait(lock, [this] { return !pending_ && !busy_; });
    quit_ = true;
  }
  wake_.notify_one();
  thread_.join();
}

void BackgroundJob::start() {
  std::unique_lock lock(mutex_);
  done_.wait(lock, [this] { return !pending_ && !busy_; });
  pending_ = true;
  wake_.notify_one();
}

void BackgroundJob::wait() {
  std::unique_lock lock(mutex_);
  done_.wait(lock, [this] { return !pending_ && !busy_; });
}

bool BackgroundJob::running() {
  std::lock_guard lock(mutex_);
  return pending_ || busy_;
}

void BackgroundJob::loop() {
  std::unique_lock lock(mutex_);
  while (true) {
    wake_.wait(lock, [this] { return pending_ || quit_; });
    if (quit_) return;
    pending_ = false;
    busy_ = true;
    lock.unlock();
    job_();
    lock.lock();
    busy_ = false;
    done_.notify_all();
  }
}

}  // namespace diminish
