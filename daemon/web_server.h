// The setup page's HTTP server (docs/web.md), on libmicrohttpd: the page itself (compiled in),
// the control commands over POST /api/command (the same command table and handlers as the
// control socket, through Hooks::command), live events over server-sent events, preview frames
// (MJPEG) from the PreviewFeed, and /healthz and /metrics for machines.
//
// Threads: libmicrohttpd runs one thread per connection (bounded by WebLimits). Nothing here
// touches the daemon's state: every command is handed to the event loop by Hooks::command, and
// events come in through broadcast(). A stream (events, preview) that cannot keep up skips what
// it missed; nobody else waits for it.
//
// route() is the whole request handling apart from the transport: a pure function of a
// WebRequest and the hooks, tested and fuzzed on its own.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "daemon/preview_feed.h"

struct MHD_Daemon;
struct MHD_Connection;

namespace diminish::daemon {

struct WebLimits {
  unsigned max_connections = 16;  // at once, all clients
  unsigned max_per_client = 8;    // at once, one address
  unsigned max_streams = 6;       // preview and event streams at once; more get 503
  size_t max_header_bytes = 16384;  // request line + headers; more: 431
  size_t max_body_bytes = 65536;    // more: 413
  unsigned idle_timeout_s = 15;     // a connection silent this long is closed (slow clients)
  double requests_per_s = 30;       // per address, sustained; bursts up to requests_burst; more: 429
  double requests_burst = 90;
  unsigned max_sessions = 16;       // logged-in browsers kept; the oldest is forgotten first
};

struct WebRequest {
  std::string method, path;            // path without the query
  std::map<std::string, std::string> query;
  std::map<std::string, std::string> headers;  // names in lower case
  std::string body;
  std::string client;                  // the peer's address, for the rate limit
  bool body_too_large = false;
};

struct WebResponse {
  int status = 200;
  std::string content_type = "application/json";
  std::string body;
  std::vector<std::pair<std::string, std::string>> headers;
  enum class Stream { None, Events, Preview } stream = Stream::None;
  PreviewView view = PreviewView::Output;  // for Stream::Preview
};

class WebServer {
 public:
  struct Hooks {
    // Runs one request of the command table ({"cmd": ..., fields}) as a client that may change
    // state, and returns its reply {"ok": true, "data": ...} or {"ok": false, "error": ...}.
    // Blocks the calling HTTP thread until the reply (or until the daemon stops).
    std::function<nlohmann::json(const nlohmann::json& request)> command;
    std::function<std::vector<std::string>()> log_lines;                        // the last log lines
    std::function<std::optional<std::string>(const std::string& model)> thumbnail;  // JPEG bytes
    std::function<std::optional<std::string>(const std::string& file)> snapshot;    // PNG bytes of STATE_DIR/snapshots/file
  };

  // `token`: the credential; empty means none (then only a loopback address may be listened on).
  WebServer(WebLimits limits, Hooks hooks, PreviewFeed& preview, std::string token);
  ~WebServer();
  WebServer(const WebServer&) = delete;
  WebServer& operator=(const WebServer&) = delete;

  // Listens on "HOST:PORT" (an IPv4 address or "localhost"; port 0: any free one). Throws
  // std::runtime_error: a malformed address, a LAN address without a credential, a port in use.
  void start(const std::string& listen);
  void stop();  // streams end, connections close, start() may not be called again
  uint16_t port() const { return port_; }
  std::string url() const;

  // Sends an event ({"type": ...}) to every events stream (loop thread; never blocks).
  void broadcast(const nlohmann::json& event);

  // The request handling without the transport (any thread). Streams are answered with their
  // headers and Stream set; serving them is the transport's.
  WebResponse route(const WebRequest& request);

  // Counters for /metrics and tests.
  uint64_t requestsRefused() const { return refused_; }
  unsigned streams() const { return streams_; }

  // Parses "HOST:PORT"; nullopt with `error` set when malformed.
  struct ListenAddress {
    uint32_t ipv4 = 0;  // network order
    uint16_t port = 0;
    bool loopback = false;
    std::string text;
  };
  static std::optional<ListenAddress> parseListen(const std::string& listen, std::string& error);

 private:
  struct EventQueue {
    std::deque<std::string> lines;
    bool dropped = false;
  };
  struct StreamContext;
  friend struct WebTransport;

  bool authorized(const WebRequest& request) const;
  bool allowRate(const std::string& client);
  std::optional<std::string> csrfProblem(const WebRequest& request) const;
  WebResponse login(const WebRequest& request);
  WebResponse command(const WebRequest& request);
  std::string newSession();

  WebLimits limits_;
  Hooks hooks_;
  PreviewFeed& preview_;
  std::string token_;
  MHD_Daemon* mhd_ = nullptr;
  uint16_t port_ = 0;
  std::string host_;
  std::atomic<bool> stopping_{false};
  std::atomic<unsigned> streams_{0};
  std::atomic<uint64_t> refused_{0};

  mutable std::mutex mutex_;  // the sessions, the rate buckets and the event queues
  std::deque<std::string> sessions_;
  struct Bucket {
    double tokens = 0;
    std::chrono::steady_clock::time_point at;
  };
  std::map<std::string, Bucket> buckets_;
  std::map<uint64_t, std::shared_ptr<EventQueue>> event_queues_;
  uint64_t next_queue_ = 1;
  std::condition_variable events_cv_;
};

// What /healthz and /metrics say, from a status object (the `status` command's data).
// healthz: 200 when the state is not degraded and a camera is open, else 503; the body lists why.
std::pair<int, nlohmann::json> healthOf(const nlohmann::json& status);
// The Prometheus text exposition format (version 0.0.4).
std::string prometheusMetrics(const nlohmann::json& status);

}  // namespace diminish::daemon
