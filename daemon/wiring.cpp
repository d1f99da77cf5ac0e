// Daemon::run: the wiring. Signals, the state directory, the control socket (bound, or handed over
// by systemd), the engine's threads, the buttons, the last model, the timers; then the event loop
// until SIGTERM, and an orderly stop.
#include <cstring>
#include <filesystem>

#include <grp.h>
#include <sys/epoll.h>
#include <sys/signalfd.h>
#include <unistd.h>

#include "algo/core/frame_range.h"
#include "config/option_mapping.h"
#include "daemon/daemon.h"
#include "daemon/systemd_notify.h"
#include "generated/build_config.h"

namespace diminish::daemon {

using nlohmann::json;
namespace fs = std::filesystem;

int Daemon::run() {
  const sigset_t signals = blockDaemonSignals();
  const int signal_fd = signalfd(-1, &signals, SFD_CLOEXEC | SFD_NONBLOCK);
  if (signal_fd < 0) {
    logLine(std::string("signalfd: ") + std::strerror(errno));
    return 1;
  }
  loop_.add(signal_fd, EPOLLIN, [this, signal_fd](uint32_t) {
    signalfd_siginfo info{};
    while (::read(signal_fd, &info, sizeof info) == sizeof info) {
      if (info.ssi_signo == SIGHUP) {
        logLine("SIGHUP: the configuration is read at start only; restart to apply changes");
        continue;
      }
      logLine(std::string("stopping on ") + strsignal(int(info.ssi_signo)));
      loop_.stop();
    }
  });

  const DaemonConfig& c = settings_.daemon;
  try {
    state_dir_.prepare();
    if (const int removed = state_dir_.removePartialFiles(); removed > 0)
      logLine("removed " + std::to_string(removed) + " partial file(s) an interrupted save left");
  } catch (const std::exception& e) {
    setDegraded(Condition::StorageError, true, e.what());
  }

  gid_t socket_group = gid_t(-1);
  if (!c.group.empty()) {
    if (const struct group* g = getgrnam(c.group.c_str())) socket_group = g->gr_gid;
    else {
      logLine("daemon.group: no group named '" + c.group + "'");
      return 1;
    }
  }
  ServerLimits limits;
  limits.max_clients = size_t(c.max_clients);
  limits.max_line_bytes = size_t(c.max_line_bytes);
  limits.max_pending = size_t(c.max_pending);
  server_ = std::make_unique<ControlServer>(
      loop_, limits,
      [this](uint64_t client, const Peer& peer, const json& id, const json& request) { handleRequest(client, peer, id, request); },
      json{{"type", "version"}, {"daemon", "diminishd"}, {"version", DIMINISH_VERSION}, {"protocol", kProtocolVersion}});
  server_->setPrivilegedGroup(socket_group);
  try {
    if (const int fd = activatedSocket(); fd >= 0) {
      server_->adopt(fd);
      logLine("control socket from systemd (socket activation)");
    } else {
      server_->listen(c.socket, socket_group);
      logLine("control socket " + c.socket);
    }
  } catch (const std::exception& e) {
    logLine(std::string("control socket: ") + e.what());
    return 1;
  }

  EngineConfig engine;
  engine.source = c.source;
  engine.intrinsics = c.intrinsics;
  if (engine.intrinsics.empty() && fs::exists(state_dir_.root() / "calibration.txt"))
    engine.intrinsics = (state_dir_.root() / "calibration.txt").string();
  engine.width = c.width;
  engine.height = c.height;
  engine.fps = c.fps;
  engine.step = c.replay_mode == ReplayMode::Step;
  engine.loop = c.replay_loop;
  const Result<FrameRange> range = parseFrameRange(c.replay_range);  // checked when the settings loaded
  if (!range) {
    logLine("daemon.replay_range: " + range.error());
    return 2;
  }
  engine.range_begin = range->begin;
  engine.range_end = range->end;
  engine.output = c.output;
  engine.output_max_bytes = uint64_t(c.output_max_mib) << 20;
  engine.gpu = settings_.gpu;
  engine.capture = settings_.capture;
  // A step replay is processed frame by frame like `diminish run`: its relocalizations in line too.
  engine.diminish = engine.step ? offlineDiminishOptionsFrom(settings_) : diminishOptionsFrom(settings_);
  engine.render = renderSettingsFrom(settings_.render);
  preview_ = std::make_unique<PreviewFeed>(settings_.web.preview_fps);
  engine_ = std::make_unique<Engine>(engine, loop_, *this);
  engine_->setPreview(preview_.get());
  engine_->start();
  if (!degraded_.empty()) engine_->setBanner(toString(degraded_.begin()->first));  // a storage error found before the engine existed
  openButtons();

  // Reload the last active model and its ROIs.
  std::vector<std::string> state_problems;
  const auto saved = state_dir_.readState(state_problems);
  for (const std::string& problem : state_problems) logLine("state file: " + problem);
  const std::string model = saved && !saved->model.empty() ? saved->model : c.model;
  if (!model.empty())
    loadModel(model, saved && saved->model == model ? std::optional(saved->rois) : std::nullopt,
              {[](json) {}, [](const std::string& e) { logLine("start: " + e); }});

  startWeb();
  loop_.addTimer(500, [this] { tick(); });
  if (const int period = watchdogPeriodMs(); period > 0) {
    logLine("watchdog every " + std::to_string(period) + " ms");
    loop_.addTimer(period, [this] {
      // Only a healthy loop pets the watchdog: this timer ran, the 500 ms tick is recent and the
      // render thread went round its loop within the last few seconds.
      const auto since_tick = std::chrono::steady_clock::now() - last_tick_;
      if (since_tick < std::chrono::seconds(5) && engine_->renderAlive(std::chrono::seconds(10))) notifySystemd("WATCHDOG=1");
    });
  }

  loop_.run();

  notifySystemd("STOPPING=1");
  // The page first: its threads may wait on replies the loop will no longer give.
  web_stopping_ = true;
  if (web_) web_->stop();
  preview_->stop();
  server_->closeAll();
  engine_->stop();
  if (worker_.busy()) logLine("finishing the work in progress (a save completes; the model stays intact)");
  worker_.stop();
  ::close(signal_fd);
  logLine("stopped");
  return 0;
}


}  // namespace diminish::daemon
