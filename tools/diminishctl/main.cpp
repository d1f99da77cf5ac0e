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
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <map>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <thread>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "daemon/command_table.h"

using nlohmann::json;
using diminish::daemon::CommandField;
using diminish::daemon::CommandSpec;
using diminish::daemon::FieldType;
using diminish::daemon::commandTable;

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
// The states in which the daemon works on camera frames count only once the camera is open: the
// daemon opens it in the background after it comes up, and a capture started before that is
// refused ("no camera: not open yet"), so `wait idle` means "ready to capture".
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
  static const std::set<std::string> with_camera = {"idle", "capturing", "diminishing", "calibrating"};
  std::optional<Connection> connection;
  bool said_waiting = false;
  std::string state = "not up";
  bool camera_not_open = false;  // in the last status
  while (true) {
    try {
      if (!connection) connection.emplace(socket_path, left_s());
      const json reply = connection->request({{"cmd", "status"}});
      const json& data = reply["data"];
      state = data.value("state", "");
      const bool ended = data.contains("source") && data["source"].value("ended", false);
      const bool camera_open = data.contains("source") && data["source"].value("open", false);
      const bool waiting_for_camera = !camera_open && with_camera.count(state);
      camera_not_open = !camera_open;
      for (const std::string& w : wanted) {
        if ((w == state && !waiting_for_camera) || (w == "ended" && ended)) {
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
      std::cerr << "diminishctl: timed out after " << timeout_s << " s waiting for " << states << " (state: " << state
                << (camera_not_open ? ", the camera not open" : "") << ")\n";
      return 3;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
  }
}

// The --option of a field: its own name with dashes, unless the table gives another.
std::string cliName(const CommandField& f) {
  if (!f.cli_name.empty()) return f.cli_name;
  std::string name = f.name;
  std::replace(name.begin(), name.end(), '_', '-');
  return name;
}

// A field's text from the command line as the JSON the daemon expects.
json fieldValue(const CommandField& f, const std::string& text) {
  const std::string what = "--" + cliName(f);
  switch (f.type) {
    case FieldType::String: return text;
    case FieldType::Number: return numbers(text, 1, f.positional ? f.name : what)[0];
    case FieldType::Integer: {
      char* end = nullptr;
      errno = 0;
      const long long v = std::strtoll(text.c_str(), &end, 10);
      if (text.empty() || *end != '\0' || errno == ERANGE) throw Failure{2, what + ": '" + text + "' is not an integer"};
      return v;
    }
    case FieldType::Vector3: return numbers(text, 3, what);
    case FieldType::Json:
      try {
        return json::parse(text);
      } catch (const json::exception& e) {
        throw Failure{2, what + ": " + e.what()};
      }
    case FieldType::Flag: return true;
  }
  return text;
}

std::string groupHelp(const std::string& word) {
  if (word == "capture") return "Pre-observation: start, stop (build the model), cancel (discard)";
  if (word == "model") return "Models in the daemon's state directory";
  if (word == "diminish") return "Diminish mode on or off";
  if (word == "roi") return "Regions of interest (cylinders in model coordinates, or image regions drawn on the output)";
  if (word == "config") return "The daemon's effective configuration";
  return word;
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
  // Every daemon command, from the daemon's command table: its words, fields and help.
  std::map<std::string, CLI::App*> commands;  // by command name
  std::map<std::string, std::string> values;   // "command/field" -> the text given
  std::map<std::string, bool> flags;
  std::map<std::string, CLI::App*> groups;  // "capture", "model", ...
  for (const CommandSpec& spec : commandTable()) {
    CLI::App* parent = &app;
    std::vector<std::string> words;
    std::stringstream cli(spec.cli);
    for (std::string word; cli >> word;) words.push_back(word);
    for (size_t i = 0; i + 1 < words.size(); ++i) {
      CLI::App*& group = groups[words[i]];
      if (!group) {
        group = parent->add_subcommand(words[i], groupHelp(words[i]));
        group->require_subcommand(1);
      }
      parent = group;
    }
    CLI::App* sub = parent->add_subcommand(words.back(), spec.help);
    commands[spec.name] = sub;
    for (const CommandField& f : spec.fields) {
      const std::string key = spec.name + "/" + f.name;
      const std::string help = f.help + (f.type == FieldType::Vector3 ? " (X,Y,Z)" : f.type == FieldType::Json ? " (JSON)" : "");
      if (f.type == FieldType::Flag) {
        sub->add_flag("--" + cliName(f), flags[key], help);
      } else if (f.positional) {
        CLI::Option* o = sub->add_option(f.name, values[key], help);
        if (f.required) o->required();
      } else {
        sub->add_option("--" + cliName(f), values[key], help);
      }
    }
    sub->callback([&request, &values, &flags, &spec] {
      request = {{"cmd", spec.name}};
      for (const CommandField& f : spec.fields) {
        const std::string key = spec.name + "/" + f.name;
        if (f.type == FieldType::Flag) {
          if (flags[key]) request[f.name] = true;
        } else if (!values[key].empty()) {
          request[f.name] = fieldValue(f, values[key]);
        }
      }
    });
  }
  commands.at("subscribe")->add_option("-n,--count", event_count, "Stop after this many events");
  CLI::App* subscribe = commands.at("subscribe");

  CLI::App* wait = app.add_subcommand("wait", "Wait for the daemon to come up and reach one of these states (polls status)");
  wait->add_option("states", wait_states,
                   "State or comma-separated states (idle, capturing, building, ready, diminishing, calibrating), or 'ended': "
                   "the replayed source has played its last frame. idle, capturing, diminishing and calibrating also wait "
                   "for the camera to be open")
      ->required();
  wait->callback([&request] { request = {{"cmd", "status"}}; });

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
