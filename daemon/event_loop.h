// The daemon's one event loop: epoll over the file descriptors it owns (control socket and its
// clients, GPIO events, signalfd, timerfds), plus calls posted from other threads (the render
// and capture threads, the worker) that run on the loop thread, woken through an eventfd.
#pragma once

#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <vector>

namespace diminish::daemon {

class EventLoop {
 public:
  using Handler = std::function<void(uint32_t events)>;  // EPOLLIN / EPOLLOUT / EPOLLHUP / EPOLLERR
  EventLoop();
  ~EventLoop();
  EventLoop(const EventLoop&) = delete;
  EventLoop& operator=(const EventLoop&) = delete;

  void add(int fd, uint32_t events, Handler handler);  // throws std::system_error
  void modify(int fd, uint32_t events);
  void remove(int fd);  // safe from inside a handler (also of another fd)

  // Thread-safe: `call` runs on the loop thread at its next turn.
  void post(std::function<void()> call);

  // Runs until stop(); returns at once if stop() was called before.
  void run();
  void stop() { running_ = false; }

  // A timerfd firing every `period_ms` (first after `period_ms`); returns its fd, to remove().
  int addTimer(int period_ms, std::function<void()> on_tick);

 private:
  void runPosted();

  int epoll_fd_ = -1;
  int wake_fd_ = -1;
  std::vector<int> timers_;
  bool running_ = true;
  std::map<int, std::shared_ptr<Handler>> handlers_;
  std::mutex posted_mutex_;
  std::deque<std::function<void()>> posted_;
};

}  // namespace diminish::daemon
