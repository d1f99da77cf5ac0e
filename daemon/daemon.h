// diminishd: the state machine and the commands, on the event loop (docs/daemon.md). One class,
// in files by concern: daemon.cpp (states, degraded conditions, status, engine reports),
// commands.cpp (the command table's handlers), calibration.cpp, buttons.cpp (buttons, LED),
// web.cpp (the setup page's server and its hooks) and wiring.cpp (run(): the socket, the engine,
// the timers).
//
//   idle --capture start--> capturing --capture stop / end of a step replay--> building --> ready
//   ready --diminish on--> diminishing --diminish off--> ready;  capturing --capture cancel--> idle|ready
//   idle|ready --calibrate start--> calibrating --calibrate stop|cancel--> idle|ready
//   idle --model load--> ready;  on start the last active model (and its ROIs) is loaded again.
// Beside the state, degraded conditions (no-camera, tracking-lost, gpu-unavailable,
// storage-error, output-error) are set and cleared as they happen. Every change is logged once,
// sent to subscribers as an event, and given to systemd as STATUS=.
#pragma once

#include <chrono>
#include <csignal>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "algo/diminish/roi.h"
#include "config/settings.h"
#include "daemon/command_table.h"
#include "daemon/control_server.h"
#include "daemon/engine.h"
#include "daemon/event_loop.h"
#include "daemon/preview_feed.h"
#include "daemon/state_dir.h"
#include "daemon/web_server.h"
#include "daemon/worker.h"

namespace diminish::hal {
class ButtonSource;
}

namespace diminish::daemon {

// Blocks SIGTERM, SIGINT and SIGHUP (and ignores SIGPIPE) in the calling thread, and so in every
// thread started after it: call it first in main(), so that only the loop's signalfd sees them.
sigset_t blockDaemonSignals();

enum class Mode { Idle, Capturing, Building, Ready, Diminishing, Calibrating };
const char* toString(Mode mode);

// Conditions in force beside the state (status.degraded), named once here.
enum class Condition { NoCamera, TrackingLost, GpuUnavailable, StorageError, OutputError };
const char* toString(Condition condition);  // "no-camera", "tracking-lost", ...

void logLine(const std::string& line);  // one line to stderr (the journal under systemd), "diminishd: " first
std::vector<std::string> recentLogLines();  // the last lines logged (at most 200), oldest first

class Daemon final : public EngineListener {
 public:
  explicit Daemon(Settings settings);
  ~Daemon() override;
  // Runs until SIGTERM or SIGINT; the process exit code.
  int run();

  // A request's answer: to a socket client, or to the log for a button.
  struct Reply {
    std::function<void(nlohmann::json)> ok;
    std::function<void(const std::string&)> error;
  };

 private:
  // EngineListener (loop thread).
  void onSource(const SourceReport& report) override;
  void onGpu(bool available, const std::string& message) override;
  void onCaptureProgress(const CaptureReport& report) override;
  void onDiminishState(DiminishState state) override;
  void onOutputError(const std::string& message) override;
  void onCalibrationProgress(const calib::CalibrationProgress& progress) override;

  // Why a step replay processes nothing more, said wherever that shows (status, diminish on, roi place).
  static constexpr const char* kSourceEnded =
      "the replayed source has ended: no frames to process (`diminishctl replay [A:B]` plays it again)";

  void handleRequest(uint64_t client, const Peer& peer, const nlohmann::json& id, const nlohmann::json& request);
  // One request of the command table from either transport: checked (permission, fields), then
  // dispatched. `client` is the socket client (0 for the web page and the buttons).
  void runCommand(const Peer& peer, const nlohmann::json& request, Reply reply, uint64_t client);
  // The setup page (wiring.cpp): its server, and a command from one of its threads run on the loop.
  void startWeb();
  nlohmann::json webCommand(const nlohmann::json& request);
  nlohmann::json webStatus() const;
  std::optional<std::string> modelThumbnail(const std::string& name) const;
  std::optional<std::string> snapshotFile(const std::string& file) const;
  void dispatch(Command command, const nlohmann::json& request, Reply reply, uint64_t client);
  void setRoisFromRequest(const nlohmann::json& request, Reply reply);
  void adjustRoi(const nlohmann::json& request, Reply reply);
  void listModels(Reply reply);
  void getConfig(const std::string& key, Reply reply);

  // Actions (shared by the socket and the buttons).
  void startCapture(Reply reply);
  void stopCapture(Reply reply);
  void cancelCapture(Reply reply);
  void setDiminish(bool on, Reply reply);
  void placeRoi(cv::Point2f pixel, double radius_px, double height_px, bool append, Reply reply);
  void placeRoi(Engine::RoiPlacement place, bool append, Reply reply);
  void placeRegion(const nlohmann::json& request, Reply reply);
  void snapshot(std::string name, Reply reply);
  void saveModel(const std::string& name, Reply reply);
  void loadModel(const std::string& name, std::optional<std::vector<Roi>> rois, Reply reply);
  void deleteModel(const std::string& name, Reply reply);
  void modelInfo(const std::string& name, Reply reply);
  void calibrate(const nlohmann::json& request, Reply reply);
  void replaySource(const std::string& range, Reply reply);
  void runAction(ButtonAction action);

  void setMode(Mode mode);
  void setDegraded(Condition condition, bool active, const std::string& reason = {});
  void useModel(std::shared_ptr<const TexturedModel> model, const std::string& name);
  std::vector<Roi> usableRois(const std::vector<Roi>& rois, const std::string& from) const;
  void setRois(std::vector<Roi> rois);
  void persistState();
  void publishStatus();
  nlohmann::json status() const;
  void event(nlohmann::json event);
  void onButtons();
  ButtonAction pressButton(const std::string& button, bool long_press);  // runs its configured action; returns it
  void tick();
  void openButtons();
  void runPendingLongPress();

  Settings settings_;
  StateDir state_dir_;
  EventLoop loop_;
  std::unique_ptr<ControlServer> server_;
  std::unique_ptr<PreviewFeed> preview_;  // before engine_: the render thread offers to it
  std::unique_ptr<Engine> engine_;
  std::unique_ptr<WebServer> web_;
  nlohmann::json web_status_ = {{"enabled", false}};
  std::atomic<bool> web_stopping_{false};
  // Frames processed a second, from the 500 ms tick (for status and /metrics).
  double frame_rate_ = 0;
  std::chrono::steady_clock::time_point rate_since_{};
  uint64_t rate_frames_ = 0;
  Worker worker_;
  std::unique_ptr<hal::ButtonSource> buttons_;
  // A long press waits briefly for the other button's: both together run daemon.ab_long.
  struct PendingLongPress {
    std::string button;
    std::chrono::steady_clock::time_point at;
  };
  std::optional<PendingLongPress> pending_long_;

  Mode mode_ = Mode::Idle;
  std::map<Condition, std::string> degraded_;    // condition -> reason
  std::shared_ptr<const TexturedModel> model_;
  std::string model_name_;                       // empty: none, or built and not saved yet
  std::vector<Roi> rois_;
  RoiBounds roi_bounds_;                         // where the model's ROIs may be (diminish/roi.h)
  std::optional<CaptureReport> capture_;
  std::string capture_phase_;
  std::optional<DiminishState> pipeline_state_;
  std::optional<calib::CalibrationProgress> calibration_;
  std::string calibration_pattern_;
  bool tracked_since_on_ = false;
  bool capture_ended_by_source_ = false;  // the last capture was stopped by the end of a step replay
  bool source_open_ = false, source_ended_ = false, gpu_available_ = false, gpu_known_ = false;
  std::string source_description_, gpu_description_;
  bool ready_sent_ = false;
  std::string last_status_line_;
  bool led_on_ = false;
  int ticks_ = 0;
  std::chrono::steady_clock::time_point started_ = std::chrono::steady_clock::now();
  std::chrono::steady_clock::time_point last_tick_ = std::chrono::steady_clock::now();
};

}  // namespace diminish::daemon
