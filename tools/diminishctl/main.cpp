// diminishctl: drives diminishd through its control socket (docs/protocol.md). Every daemon
// command has a subcommand; output is readable by default and the reply's data as JSON with
// --json; a failure exits non-zero with the daemon's error text on stderr.
//
// Exit codes: 0 done, 1 the daemon refused or failed, 2 bad usage, 3 no daemon / connection lost
// / timed out.
#include <poll.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <functional>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <thread>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

using nlohmann::json;

namespace {

struct Failure {
  int code;
  std::string message;
};

class Connection {
 public:
  Connection(const std::string& path, double timeout_s) : timeout_ms_(int(timeout_s * 1000)) {
    fd_ = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
    if (fd_ < 0) throw Failure{3, std::string("socket: ") + std::strerror(errno)};
    sockaddr_un address{};
    address.sun_family = AF_UNIX;
    if (path.size() >= sizeof address.sun_path) throw Failure{2, "socket path too long: " + path};
    std::memcpy(address.sun_path, path.c_str(), path.size() + 1);
    if (::connect(fd_, reinterpret_cast<const sockaddr*>(&address), sizeof address) != 0)
      throw Failure{3, "cannot connect to " + path + ": " + std::strerror(errno) + " (is diminishd running?)"};
    version_ = readMessage();
    if (version_.value("type", "") == "error") throw Failure{3, version_.value("error", "refused")};
  }
  ~Connection() {
    if (fd_ >= 0) ::close(fd_);
  }
  const json& version() const { return version_; }

  // Sends a request and waits for the reply carrying its id (events in between go to `on_event`).
  json request(json request, const std::function<void(const json&)>& on_event = {}) {
    request["id"] = next_id_++;
    const std::string line = request.dump() + "\n";
    if (::send(fd_, line.data(), line.size(), MSG_NOSIGNAL) != ssize_t(line.size()))
      throw Failure{3, std::string("sending: ") + std::strerror(errno)};
    while (true) {
      json message = readMessage();
      if (message.contains("id") && message["id"] == request["id"]) return message;
      if (message.contains("type") && on_event) on_event(message);
    }
  }

  json readMessage(int timeout_ms = -2) {
    if (timeout_ms == -2) timeout_ms = timeout_ms_;
    while (true) {
      const auto newline = buffer_.find('\n');
      if (newline != std::string::npos) {
        const std::string line = buffer_.substr(0, newline);
        buffer_.erase(0, newline + 1);
        try {
          return json::parse(line);
        } catch (const json::exception& e) {
          throw Failure{3, std::string("the daemon sent malformed JSON: ") + e.what()};
        }
      }
      pollfd p{fd_, POLLIN, 0};
      const int ready = ::poll(&p, 1, timeout_ms);
      if (ready == 0) throw Failure{3, "timed out waiting for the daemon"};
      if (ready < 0) {
        if (errno == EINTR) continue;
        throw Failure{3, std::string("poll: ") + std::strerror(errno)};
      }
      char chunk[65536];
      const ssize_t n = ::recv(fd_, chunk, sizeof chunk, 0);
      if (n <= 0) throw Failure{3, "the daemon closed the connection"};
      buffer_.append(chunk, size_t(n));
    }
  }

 private:
  int fd_ = -1;
  int timeout_ms_;
  int64_t next_id_ = 1;
  std::string buffer_;
  json version_;
};

// Readable output: one "key: value" line per field, nested objects indented.
void printReadable(const json& value, int indent = 0) {
  const std::string pad(size_t(indent) * 2, ' ');
  if (value.is_object()) {
    for (const auto& [key, item] : value.items()) {
      if (item.is_object() && !item.empty()) {
        std::cout << pad << key << ":\n";
        printReadable(item, indent + 1);
      } else if (item.is_array() && !item.empty() && (item[0].is_object() || item[0].is_array())) {
        std::cout << pad << key << ":\n";
        for (const auto& element : item) {
          std::cout << pad << "  -\n";
          printReadable(element, indent + 2);
        }
      } else {
        std::cout << pad << key << ": " << (item.is_string() ? item.get<std::string>() : item.dump()) << "\n";
      }
    }
  } else if (value.is_string()) {
    std::cout << pad << value.get<std::string>() << "\n";
  } else {
    std::cout << pad << value.dump() << "\n";
  }
}

std::vector<double> numbers(const std::string& text, size_t count, const std::string& what) {
  std::vector<double> values;
  std::stringstream in(text);
  std::string item;
  while (std::getline(in, item, ',')) {
    char* end = nullptr;
    const double v = std::strtod(item.c_str(), &end);
    if (item.empty() || *end != '\0' || !std::isfinite(v)) throw Failure{2, what + ": '" + item + "' is not a number"};
    values.push_back(v);
  }
  if (values.size() != count) throw Failure{2, what + ": expected " + std::to_string(count) + " comma-separated numbers"};
  return values;
}

// `wait`: connects as soon as the daemon is up (a missing or stale socket is waited for, not an
// error), then polls status until the state is one of `states` ("ended": the source has ended).
int waitFor(const std::string& socket_path, const std::string& states, double timeout_s, bool as_json) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(int64_t(timeout_s * 1000));
  const auto left_s = [&] {
    return std::max(0.1, std::chrono::duration<double>(deadline - std::chrono::steady_clock::now()).count());
  };
  std::vector<std::string> wanted;
  std::stringstream list(states);
  static const std::set<std::string> known = {"idle", "capturing", "building", "ready", "diminishing", "calibrating", "ended"};
  for (std::string s; std::getline(list, s, ',');) {
    if (!known.count(s))
      throw Failure{2, "wait: unknown state '" + s + "' (idle, capturing, building, ready, diminishing, calibrating, ended)"};
    wanted.push_back(s);
  }
  std::optional<Connection> connection;
  bool said_waiting = false;
  std::string state = "not up";
  while (true) {
    try {
      if (!connection) connection.emplace(socket_path, left_s());
      const json reply = connection->request({{"cmd", "status"}});
      const json& data = reply["data"];
      state = data.value("state", "");
      const bool ended = data.contains("source") && data["source"].value("ended", false);
      for (const std::string& w : wanted) {
        if (w == state || (w == "ended" && ended)) {
          if (as_json) std::cout << data.dump(2) << "\n";
          else std::cout << w << "\n";
          return 0;
        }
      }
    } catch (const Failure& f) {
      if (f.code != 3) throw;
      connection.reset();  // not up yet, or it went away: try again until the deadline
      if (!said_waiting) std::cerr << "diminishctl: waiting for the daemon at " << socket_path << " (" << f.message << ")\n";
      said_waiting = true;
    }
    if (std::chrono::steady_clock::now() > deadline) {
      std::cerr << "diminishctl: timed out after " << timeout_s << " s waiting for " << states << " (state: " << state << ")\n";
      return 3;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
  }
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"diminishctl: control diminishd through its socket (docs/protocol.md)"};
  app.require_subcommand(1);
  std::string socket_path = std::getenv("DIMINISH_SOCKET") ? std::getenv("DIMINISH_SOCKET") : "/run/diminish/diminishd.sock";
  bool as_json = false;
  double timeout_s = 120;
  app.add_option("-s,--socket", socket_path, "The daemon's control socket (default $DIMINISH_SOCKET or /run/diminish/diminishd.sock)");
  app.add_flag("-j,--json", as_json, "Print the reply's data as JSON");
  app.add_option("-t,--timeout", timeout_s, "Seconds to wait for a reply (wait: for the state)")->capture_default_str();
  // Options of the tool itself may follow the subcommand too: `diminishctl wait ready --timeout 600`.
  app.fallthrough();

  json request;
  std::string wait_states;
  int event_count = -1;
  const auto simple = [&](CLI::App* parent, const std::string& name, const std::string& cmd, const std::string& help) {
    CLI::App* sub = parent->add_subcommand(name, help);
    sub->callback([&request, cmd] { request = {{"cmd", cmd}}; });
    return sub;
  };
  simple(&app, "status", "status", "The daemon's state, degraded conditions, model, ROIs, camera");
  simple(&app, "version", "version", "The daemon's version and protocol");

  CLI::App* capture = app.add_subcommand("capture", "Pre-observation: start, stop (build the model), cancel (discard)");
  capture->require_subcommand(1);
  simple(capture, "start", "capture.start", "Start capturing (the camera should move around the scene)");
  simple(capture, "stop", "capture.stop", "Stop and build the model (waits for it)");
  simple(capture, "cancel", "capture.cancel", "Discard the capture in progress");

  CLI::App* model = app.add_subcommand("model", "Models in the daemon's state directory");
  model->require_subcommand(1);
  static std::string model_name;
  for (const auto& [name, cmd, help] : {std::tuple{"save", "model.save", "Save the current model (and its ROIs) under NAME"},
                                        std::tuple{"load", "model.load", "Load the model NAME"},
                                        std::tuple{"delete", "model.delete", "Delete the model NAME"}}) {
    CLI::App* sub = model->add_subcommand(name, help);
    sub->add_option("name", model_name, "Model name (letters, digits, . _ -)")->required();
    const std::string command = cmd;
    sub->callback([&request, command] { request = {{"cmd", command}, {"name", model_name}}; });
  }
  simple(model, "list", "model.list", "The stored models");
  {
    CLI::App* info = model->add_subcommand("info", "About a stored model (default: the active one)");
    info->add_option("name", model_name, "Model name");
    info->callback([&request] {
      request = {{"cmd", "model.info"}};
      if (!model_name.empty()) request["name"] = model_name;
    });
  }

  CLI::App* diminish = app.add_subcommand("diminish", "Diminish mode on or off");
  diminish->require_subcommand(1);
  simple(diminish, "on", "diminish.on", "Diminish the ROIs (needs a model)");
  simple(diminish, "off", "diminish.off", "Back to passthrough");

  CLI::App* roi = app.add_subcommand("roi", "Regions of interest (cylinders in model coordinates)");
  roi->require_subcommand(1);
  static double px = 0, py = 0, radius_px = 0, height_px = 0, radius = 0, height = 0, radius_delta = 0, height_delta = 0;
  static bool append = false;
  static int index = 0;
  static std::string base, axis, move, tilt, rois_json;
  {
    CLI::App* place = roi->add_subcommand("place", "An ROI standing on the surface under pixel X Y of the output");
    place->add_option("x", px, "Pixel column")->required();
    place->add_option("y", py, "Pixel row")->required();
    place->add_option("--radius", radius_px, "Radius in pixels at its depth (default: the daemon's)");
    place->add_option("--height", height_px, "Height in pixels at its depth (default: the daemon's)");
    place->add_flag("--append", append, "Add to the ROIs instead of replacing them");
    place->callback([&request] {
      request = {{"cmd", "roi.place"}, {"x", px}, {"y", py}, {"append", append}};
      if (radius_px > 0) request["radius_px"] = radius_px;
      if (height_px > 0) request["height_px"] = height_px;
    });
    CLI::App* set = roi->add_subcommand("set", "An ROI in model coordinates (or a JSON list with --rois)");
    set->add_option("--base", base, "X,Y,Z: centre of its base");
    set->add_option("--axis", axis, "X,Y,Z: its axis (default: the model's up)");
    set->add_option("--radius", radius, "Radius (model units)");
    set->add_option("--height", height, "Height (model units)");
    set->add_option("--rois", rois_json, "A JSON array of {base, axis, radius, height}");
    set->add_flag("--append", append, "Add to the ROIs instead of replacing them");
    set->callback([&request] {
      request = {{"cmd", "roi.set"}, {"append", append}};
      if (!rois_json.empty()) {
        try {
          request["rois"] = json::parse(rois_json);
        } catch (const json::exception& e) {
          throw Failure{2, std::string("--rois: ") + e.what()};
        }
        return;
      }
      if (base.empty()) throw Failure{2, "roi set needs --base, --radius and --height (or --rois)"};
      json one = {{"base", numbers(base, 3, "--base")}, {"radius", radius}, {"height", height}};
      if (!axis.empty()) one["axis"] = numbers(axis, 3, "--axis");
      request["roi"] = one;
    });
    CLI::App* adjust = roi->add_subcommand("adjust", "Move, resize or tilt an ROI");
    adjust->add_option("--index", index, "Which ROI (default 0)");
    adjust->add_option("--move", move, "X,Y,Z added to the base (model units)");
    adjust->add_option("--radius-delta", radius_delta, "Added to the radius");
    adjust->add_option("--height-delta", height_delta, "Added to the height");
    adjust->add_option("--tilt", tilt, "X,Y,Z rotation vector applied to the axis (radians)");
    adjust->callback([&request] {
      request = {{"cmd", "roi.adjust"}, {"index", index}, {"radius_delta", radius_delta}, {"height_delta", height_delta}};
      if (!move.empty()) request["move"] = numbers(move, 3, "--move");
      if (!tilt.empty()) request["tilt"] = numbers(tilt, 3, "--tilt");
    });
    simple(roi, "clear", "roi.clear", "Remove every ROI");
  }

  static std::string snapshot_name;
  CLI::App* snapshot = app.add_subcommand("snapshot", "Write the current input and output frames into the state directory");
  snapshot->add_option("name", snapshot_name, "Snapshot name (default: snapshot-<UTC time>)");
  snapshot->callback([&request] {
    request = {{"cmd", "snapshot"}};
    if (!snapshot_name.empty()) request["name"] = snapshot_name;
  });

  static std::string calibrate_action = "start";
  CLI::App* calibrate = app.add_subcommand("calibrate", "Camera calibration from a pattern (start, stop, cancel, status)");
  calibrate->add_option("action", calibrate_action, "start, stop, cancel or status")->capture_default_str();
  static std::string pattern;
  calibrate->add_option("--pattern", pattern, "Pattern spec, e.g. chessboard:9x6:25 (default: the daemon's)");
  calibrate->callback([&request] {
    request = {{"cmd", "calibrate"}, {"action", calibrate_action}};
    if (!pattern.empty()) request["pattern"] = pattern;
  });

  static std::string button_name, button_press = "short";
  CLI::App* button = app.add_subcommand("button", "Act as if a kiosk button was pressed (runs its configured action)");
  button->add_option("button", button_name, "a, b, or ab (both held together: always long)")->required();
  button->add_option("press", button_press, "short or long")->capture_default_str();
  button->callback([&request] { request = {{"cmd", "button.press"}, {"button", button_name}, {"press", button_press}}; });

  CLI::App* config = app.add_subcommand("config", "The daemon's effective configuration");
  config->require_subcommand(1);
  static std::string config_key;
  CLI::App* get = config->add_subcommand("get", "All of it (TOML), or one option section.key");
  get->add_option("key", config_key, "section.key");
  get->callback([&request] {
    request = {{"cmd", "config.get"}};
    if (!config_key.empty()) request["key"] = config_key;
  });

  CLI::App* subscribe = app.add_subcommand("subscribe", "Print the daemon's events as they come (one JSON object a line)");
  subscribe->add_option("-n,--count", event_count, "Stop after this many events");
  subscribe->callback([&request] { request = {{"cmd", "subscribe"}}; });

  CLI::App* wait = app.add_subcommand("wait", "Wait for the daemon to come up and reach one of these states (polls status)");
  wait->add_option("states", wait_states,
                   "State or comma-separated states (idle, capturing, building, ready, diminishing, calibrating), or 'ended': "
                   "the replayed source has played its last frame")
      ->required();
  wait->callback([&request] { request = {{"cmd", "status"}}; });

  static std::string replay_range;
  CLI::App* replay = app.add_subcommand("replay", "Play a replayed source again, on frames A:B (default: daemon.replay_range)");
  replay->add_option("range", replay_range, "A:B, 0-based frame indices, B exclusive (either may be empty)");
  replay->callback([&request] {
    request = {{"cmd", "source.replay"}};
    if (!replay_range.empty()) request["range"] = replay_range;
  });

  static std::string raw;
  CLI::App* send = app.add_subcommand("send", "Send one raw JSON request and print the whole reply");
  send->add_option("request", raw, "The request object (an id is added)")->required();
  send->callback([&request] {
    try {
      request = json::parse(raw);
    } catch (const json::exception& e) {
      throw Failure{2, std::string("not JSON: ") + e.what()};
    }
  });

  try {
    try {
      app.parse(argc, argv);
    } catch (const CLI::ParseError& e) {
      return app.exit(e) == 0 ? 0 : 2;
    }
    if (wait->parsed()) return waitFor(socket_path, wait_states, timeout_s, as_json);
    Connection connection(socket_path, timeout_s);
    const json reply = connection.request(request);
    if (send->parsed()) {
      std::cout << reply.dump() << "\n";
      return reply.value("ok", false) ? 0 : 1;
    }
    if (!reply.value("ok", false)) {
      std::cerr << "diminishctl: " << reply.value("error", std::string("failed")) << "\n";
      return 1;
    }
    const json data = reply.value("data", json::object());
    if (subscribe->parsed()) {
      for (int seen = 0; event_count < 0 || seen < event_count; ++seen)
        std::cout << connection.readMessage(-1).dump() << std::endl;
      return 0;
    }
    if (as_json) {
      std::cout << data.dump(2) << "\n";
    } else if (data.contains("text") && data["text"].is_string()) {
      std::cout << data["text"].get<std::string>();
    } else if (data.empty()) {
      std::cout << "ok\n";
    } else {
      printReadable(data);
    }
    return 0;
  } catch (const Failure& f) {
    std::cerr << "diminishctl: " << f.message << "\n";
    return f.code;
  }
}
