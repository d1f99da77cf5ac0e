// What the daemon's integration tests share: a temporary directory, diminishd started as a child
// process with --set overrides (stderr to a log), diminishctl run as a command, and a raw socket
// client for what diminishctl would never send.
#pragma once

#include <chrono>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <sys/types.h>

#include <nlohmann/json.hpp>

namespace diminish::test {

class TempDir {
 public:
  TempDir();
  ~TempDir();
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

class DaemonProcess {
 public:
  // Starts build/bin/diminishd with `overrides` (each "section.key=value") and extra environment.
  DaemonProcess(const std::vector<std::string>& overrides, const std::string& log_file,
                const std::vector<std::string>& environment = {});
  ~DaemonProcess();  // SIGKILL if still running
  pid_t pid() const { return pid_; }
  bool running();
  // SIGTERM and wait; the exit status (or -1 when it had to be killed after `timeout`).
  int terminate(std::chrono::seconds timeout = std::chrono::seconds(60));
  int wait(std::chrono::seconds timeout);
  std::string log() const;

 private:
  pid_t pid_ = -1;
  std::string log_file_;
  std::optional<int> status_;
};

struct CtlResult {
  int rc = -1;
  std::string output;  // stdout and stderr
  nlohmann::json data;  // parsed stdout when rc == 0 and it is JSON
};
// diminishctl --socket SOCKET --json ARGS (ARGS are shell words, already quoted where needed).
CtlResult ctl(const std::string& socket, const std::string& args);
// Polls `status` until `pred` holds; false on timeout.
bool waitForStatus(const std::string& socket, const std::function<bool(const nlohmann::json&)>& pred,
                   std::chrono::seconds timeout, nlohmann::json* last = nullptr);

class RawClient {
 public:
  explicit RawClient(const std::string& socket);
  ~RawClient();
  bool connected() const { return fd_ >= 0; }
  bool sendRaw(const std::string& bytes);
  // The next line as JSON; nullopt on timeout or when the daemon closed the connection.
  std::optional<nlohmann::json> readJson(std::chrono::milliseconds timeout = std::chrono::milliseconds(10000));
  // True when the daemon closed the connection (EOF within `timeout`).
  bool closedByPeer(std::chrono::milliseconds timeout = std::chrono::milliseconds(10000));
  void close();

 private:
  int fd_ = -1;
  std::string buffer_;
};

std::string shellQuote(const std::string& word);
// Runs `command` in a shell; its exit status (-1 when it did not exit), stdout and stderr in `output`.
int shell(const std::string& command, std::string& output);

}  // namespace diminish::test
