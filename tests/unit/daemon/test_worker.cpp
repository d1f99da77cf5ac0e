// daemon/worker.h: jobs run in order on one thread, and the idle hook (where the daemon gives the
// heap's free pages back) runs once each time the queue drains, after the last job and never
// between two jobs that were waiting together.
#include <future>
#include <mutex>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "daemon/worker.h"

using diminish::daemon::Worker;

namespace {

struct Trace {
  std::mutex mutex;
  std::vector<std::string> steps;
  void add(std::string step) {
    std::lock_guard lock(mutex);
    steps.push_back(std::move(step));
  }
  std::vector<std::string> get() {
    std::lock_guard lock(mutex);
    return steps;
  }
};

}  // namespace

TEST(Worker, TheIdleHookRunsOnceAfterTheJobsThatWaitedTogether) {
  Trace trace;
  std::promise<void> release;
  std::shared_future<void> released = release.get_future().share();
  {
    Worker worker([&] { trace.add("idle"); });
    // The first job blocks until the other two are queued, so all three wait together.
    worker.submit([&] {
      released.wait();
      trace.add("a");
    });
    worker.submit([&] { trace.add("b"); });
    worker.submit([&] { trace.add("c"); });
    release.set_value();
    worker.stop();
  }
  EXPECT_EQ(trace.get(), (std::vector<std::string>{"a", "b", "c", "idle"}));
}

TEST(Worker, TheIdleHookRunsAgainEachTimeTheQueueDrains) {
  Trace trace;
  Worker worker([&] { trace.add("idle"); });
  for (const char* job : {"save", "load"}) {
    std::promise<void> go, last_ran;
    std::shared_future<void> may_go = go.get_future().share();
    std::future<void> done = last_ran.get_future();
    worker.submit([&, job, may_go] {
      may_go.wait();  // until the next job is queued too: the queue drains once, after both
      trace.add(job);
    });
    worker.submit([&] { last_ran.set_value(); });  // last in the queue: the hook follows it
    go.set_value();
    done.wait();
    while (worker.busy()) std::this_thread::yield();  // busy until the hook is done
  }
  worker.stop();
  EXPECT_EQ(trace.get(), (std::vector<std::string>{"save", "idle", "load", "idle"}));
}

TEST(Worker, AJobSubmittedWhileTheHookRunsIsNotLost) {
  Trace trace;
  std::promise<void> in_hook;
  std::promise<void> leave_hook;
  std::shared_future<void> may_leave = leave_hook.get_future().share();
  bool first = true;
  Worker worker([&] {
    trace.add("idle");
    if (first) {
      first = false;
      in_hook.set_value();
      may_leave.wait();  // submit() must not wait for the hook
    }
  });
  worker.submit([&] { trace.add("a"); });
  in_hook.get_future().wait();
  worker.submit([&] { trace.add("b"); });
  leave_hook.set_value();
  worker.stop();
  EXPECT_EQ(trace.get(), (std::vector<std::string>{"a", "idle", "b", "idle"}));
}
