// BackgroundJob (algo/core/background_job.h): one run per start(), wait() after it, start() and
// the destructor never leave a run behind. Checked by counters and a held latch, not by time.
#include <atomic>
#include <future>
#include <thread>

#include <gtest/gtest.h>

#include "algo/core/background_job.h"

using diminish::BackgroundJob;

TEST(BackgroundJob, RunsOncePerStartAndWaitSeesItDone) {
  int runs = 0;  // written by the job, read after wait(): wait() orders the two
  BackgroundJob job([&] { ++runs; });
  job.wait();  // nothing started: returns at once
  EXPECT_EQ(runs, 0);
  for (int i = 1; i <= 50; ++i) {
    job.start();
    job.wait();
    ASSERT_EQ(runs, i);
  }
}

TEST(BackgroundJob, StartWaitsForTheRunInProgressAndTheDestructorForTheLast) {
  std::promise<void> release;
  std::shared_future<void> released = release.get_future().share();
  std::atomic<int> started{0}, finished{0};
  {
    BackgroundJob job([&] {
      ++started;
      if (started == 1) released.wait();  // the first run is held until released
      ++finished;
    });
    job.start();
    std::atomic<bool> second_started{false};
    std::thread starter([&] {
      job.start();  // must wait for the held run
      second_started = true;
    });
    while (started.load() < 1) std::this_thread::yield();
    // Held: the second start() cannot have returned, and the first run has not finished.
    EXPECT_FALSE(second_started.load());
    EXPECT_EQ(finished.load(), 0);
    release.set_value();
    starter.join();
    EXPECT_TRUE(second_started.load());
    // The destructor waits for the second run rather than dropping it.
  }
  EXPECT_EQ(started.load(), 2);
  EXPECT_EQ(finished.load(), 2);
}

TEST(BackgroundJob, RunningSaysWhetherARunIsLeftWithoutWaiting) {
  std::promise<void> release;
  std::shared_future<void> released = release.get_future().share();
  int runs = 0;  // written by the job, read once running() said false: running() orders the two
  BackgroundJob job([&] {
    released.wait();
    ++runs;
  });
  EXPECT_FALSE(job.running());  // nothing started
  job.start();
  EXPECT_TRUE(job.running());  // held (pending or in progress): returns at once all the same
  EXPECT_TRUE(job.running());
  release.set_value();
  while (job.running()) std::this_thread::yield();
  EXPECT_EQ(runs, 1);
}
