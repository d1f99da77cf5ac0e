// One background thread for slow work that must never sit on the frame path or block the event
// loop: saving, loading and deleting models, building a model at the end of a capture, writing
// snapshots. Jobs run in order; results go back to the loop through EventLoop::post.
// When the last waiting job is done the worker runs its idle hook once, on its own thread: the
// daemon gives the heap's free pages back there (returnFreedHeapToSystem), after the work that
// leaves big transient peaks and away from the frame path.
#pragma once

#include <condition_variable>
#include <deque>
#include <functional>
#include <mutex>
#include <thread>

namespace diminish::daemon {

class Worker {
 public:
  explicit Worker(std::function<void()> when_idle = {})
      : when_idle_(std::move(when_idle)), thread_([this] { loop(); }) {}
  ~Worker() { stop(); }
  Worker(const Worker&) = delete;
  Worker& operator=(const Worker&) = delete;

  void submit(std::function<void()> job) {
    {
      std::lock_guard lock(mutex_);
      jobs_.push_back(std::move(job));
    }
    wake_.notify_one();
  }
  // True while a job runs or waits.
  bool busy() const {
    std::lock_guard lock(mutex_);
    return running_ || !jobs_.empty();
  }
  // Finishes the jobs already submitted (a save in progress completes: the model stays intact),
  // then joins.
  void stop() {
    {
      std::lock_guard lock(mutex_);
      quit_ = true;
    }
    wake_.notify_one();
    if (thread_.joinable()) thread_.join();
  }

 private:
  void loop() {
    std::unique_lock lock(mutex_);
    while (true) {
      wake_.wait(lock, [this] { return quit_ || !jobs_.empty(); });
      if (jobs_.empty()) return;  // quit and nothing left
      std::function<void()> job = std::move(jobs_.front());
      jobs_.pop_front();
      running_ = true;
      lock.unlock();
      job();
      lock.lock();
      if (jobs_.empty() && when_idle_) {
        lock.unlock();  // the hook may take a while; submit() must not wait for it
        when_idle_();
        lock.lock();
      }
      running_ = false;
    }
  }

  mutable std::mutex mutex_;
  std::condition_variable wake_;
  std::deque<std::function<void()>> jobs_;
  bool quit_ = false, running_ = false;
  std::function<void()> when_idle_;  // declared before thread_: set before the loop starts
  std::thread thread_;
};

}  // namespace diminish::daemon
