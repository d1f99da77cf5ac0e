// One job, run again and again on a thread of its own: start() hands it over, wait() returns once
// it is done. The frame path uses it to overlap work that the next step does not need yet (the
// colour ratios of frame t, the tracking reference for frame t+1, a relocalization). The job is fixed at
// construction, so that starting it allocates nothing. Between start() and wait() the job owns
// whatever it works on: the caller must not write it.
#pragma once

#include <condition_variable>
#include <functional>
#include <mutex>
#include <thread>

namespace diminish {

class BackgroundJob {
 public:
  explicit BackgroundJob(std::function<void()> job);
  ~BackgroundJob();  // waits for a job in progress, then stops the thread
  BackgroundJob(const BackgroundJob&) = delete;
  BackgroundJob& operator=(const BackgroundJob&) = delete;

  // Runs the job once more; waits first when it is still running.
  void start();
  // Returns once no job is running (at once when none was started).
  void wait();
  // Whether a run is pending or in progress, without waiting. False means what the last run wrote
  // may be read (the check orders it as wait() does).
  bool running();

 private:
  void loop();

  std::function<void()> job_;
  std::mutex mutex_;
  std::condition_variable wake_, done_;
  bool pending_ = false, busy_ = false, quit_ = false;
  std::thread thread_;  // last: started once the rest exists
};

}  // namespace diminish
