// The calibrate command: a calibration session on the render thread, finished on the worker,
// stored in the state directory and used at once (docs/calibration.md).
#include <filesystem>
#include <sstream>

#include "algo/calib/calibration_store.h"
#include "algo/core/atomic_file.h"
#include "daemon/daemon.h"
#include "daemon/request_fields.h"
#include "generated/build_config.h"

namespace diminish::daemon {

using nlohmann::json;
namespace fs = std::filesystem;

// status, stop (calibrate from the views kept, store it, use it), cancel.
void Daemon::calibrate(const json& r, Reply reply) {
  const std::string action = text(r, "action", "start");
  const Mode back = model_ ? Mode::Ready : Mode::Idle;
  if (action == "status") {
    if (mode_ != Mode::Calibrating) return reply.error("not calibrating");
    return reply.ok(status()["calibration"]);
  }
  if (action == "cancel") {
    if (mode_ != Mode::Calibrating) return reply.error("not calibrating");
    engine_->cancelCalibration();
    engine_->setMode(EngineMode::Passthrough);
    calibration_.reset();
    setMode(back);
    return reply.ok(json::object());
  }
  if (action == "start") {
    if (mode_ != Mode::Idle && mode_ != Mode::Ready) return reply.error(std::string("busy: ") + toString(mode_));
    if (!source_open_) return reply.error("no camera");
    const Result<calib::PatternSpec> pattern =
        calib::parsePatternSpec(text(r, "pattern", settings_.daemon.calibration_pattern));
    if (!pattern) throw std::invalid_argument("'pattern': " + pattern.error());
    calib::SessionOptions options;
    options.pattern = *pattern;
    engine_->startCalibration(options, [this, reply, options](std::string error) {
      if (!error.empty()) return reply.error(error);
      calibration_pattern_ = options.pattern.describe();
      calibration_ = calib::CalibrationProgress{};
      engine_->setMode(EngineMode::Calibrate);
      setMode(Mode::Calibrating);
      reply.ok({{"pattern", calibration_pattern_}});
    });
    return;
  }
  if (action != "stop") throw std::invalid_argument("'action' is start, status, stop or cancel");
  if (mode_ != Mode::Calibrating) return reply.error("not calibrating");
  engine_->setMode(EngineMode::Passthrough);
  engine_->stopCalibration([this, reply, back](std::shared_ptr<calib::CalibrationSession> session) {
    if (!session) {
      setMode(back);
      return reply.error("no calibration session");
    }
    const std::string identity = source_description_, pattern = calibration_pattern_;
    const fs::path text_file = state_dir_.root() / "calibration.txt";
    worker_.submit([this, session, identity, pattern, text_file, reply, back] {
      const calib::CalibrationOutcome outcome = session->finish();
      std::string error = outcome.ok() ? "" : outcome.message;
      json data;
      if (outcome.ok()) {
        try {
          const CameraIntrinsics& k = outcome.report->intrinsics;
          calib::StoredCalibration stored = calib::storedCalibrationFrom(*outcome.report, identity, {k.width, k.height, std::nullopt},
                                                                         pattern, DIMINISH_VERSION);
          const fs::path file = calib::CalibrationStore(state_dir_.root()).save(stored);
          // The daemon's own calibration file, read at the next start (daemon.intrinsics empty).
          std::ostringstream line;
          line.precision(12);
          line << k.fx << " " << k.fy << " " << k.cx << " " << k.cy;
          for (double d : k.distortion) line << " " << d;
          line << "\n";
          if (const Result<void> written = writeFileAtomically(text_file, line.str()); !written)
            throw std::runtime_error(written.error());
          data = {{"rms_px", outcome.report->rms_px}, {"verdict", calib::toString(outcome.report->verdict)},
                  {"views", outcome.report->views_used}, {"coverage", outcome.report->coverage}, {"id", stored.id},
                  {"fx", k.fx}, {"fy", k.fy}, {"cx", k.cx}, {"cy", k.cy}};
        } catch (const std::exception& e) {
          error = std::string("storing the calibration: ") + e.what();
        }
      }
      const std::optional<CameraIntrinsics> k = outcome.ok() ? std::optional(outcome.report->intrinsics) : std::nullopt;
      loop_.post([this, error, data, k, reply, back] {
        calibration_.reset();
        setMode(back);
        if (!error.empty()) return reply.error("calibration: " + error);
        engine_->setCamera(*k);
        logLine("calibration stored and in use: " + data.dump());
        event({{"type", "calibration"}, {"event", "done"}, {"rms_px", data["rms_px"]}});
        reply.ok(data);
      });
    });
  });
}

// ---- actions ----

}  // namespace diminish::daemon
