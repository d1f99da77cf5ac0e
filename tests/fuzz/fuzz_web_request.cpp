// The setup page's request handling (daemon/web_server.cpp, WebServer::route): the input is one
// HTTP request as a client writes it (request line, headers, body), split here the way
// libmicrohttpd hands it over (method, path, query, lower-cased headers, body), and routed with
// a credential configured, against hooks that answer like the daemon (a status, a command's
// error). libmicrohttpd's own parser is Debian's library, not built with coverage here; it is
// exercised over real sockets by tests/integration/test_daemon_web.cpp.
#include <atomic>
#include <chrono>
#include <string>
#include <thread>

#include <nlohmann/json.hpp>

#include "daemon/web_server.h"

using namespace diminish::daemon;
using nlohmann::json;

namespace {

struct Harness {
  PreviewFeed preview{1000};
  std::atomic<bool> quit{false};
  std::thread feeder;  // offers a frame whenever one is watched (preview.jpg waits for one)
  WebServer server;

  static WebLimits limits() {
    WebLimits l;
    l.requests_per_s = 1e9;  // the rate limit would turn most inputs into 429
    l.requests_burst = 1e9;
    return l;
  }
  static WebServer::Hooks hooks() {
    WebServer::Hooks h;
    h.command = [](const json& request) -> json {
      if (request.value("cmd", "") == "status")
        return {{"ok", true},
                {"data", {{"state", "ready"}, {"degraded", json::array()}, {"source", {{"open", true}, {"frames_read", 3}}}}}};
      return {{"ok", false}, {"error", "refused by the fuzz harness"}};
    };
    h.log_lines = [] { return std::vector<std::string>{"a line"}; };
    h.thumbnail = [](const std::string& name) -> std::optional<std::string> {
      if (name == "cube") return std::string("\xff\xd8\xff\xd9", 4);
      return std::nullopt;
    };
    h.snapshot = [](const std::string&) -> std::optional<std::string> { return std::nullopt; };
    return h;
  }

  Harness() : server(limits(), hooks(), preview, "fuzz-credential-0123") {
    feeder = std::thread([this] {
      const cv::Mat frame(8, 8, CV_8UC3, cv::Scalar::all(128)), mask(8, 8, CV_8U, cv::Scalar(255));
      int64_t t = 1;
      while (!quit) {
        t += 1'000'000'000;
        if (preview.wants(PreviewView::Output, t)) preview.offer(PreviewView::Output, t, frame);
        if (preview.wants(PreviewView::Input, t)) preview.offer(PreviewView::Input, t, frame);
        if (preview.wants(PreviewView::Ibr, t)) preview.offer(PreviewView::Ibr, t, frame);
        if (preview.wants(PreviewView::Mask, t)) preview.offer(PreviewView::Mask, t, frame, mask);
        std::this_thread::sleep_for(std::chrono::microseconds(200));
      }
    });
  }
  ~Harness() {
    quit = true;
    feeder.join();
  }
};

std::string lower(std::string s) {
  for (char& c : s) c = char(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

std::string decodePercent(const std::string& s) {  // as libmicrohttpd unescapes the path
  std::string out;
  for (size_t i = 0; i < s.size(); ++i) {
    if (s[i] == '%' && i + 2 < s.size() && std::isxdigit(static_cast<unsigned char>(s[i + 1])) &&
        std::isxdigit(static_cast<unsigned char>(s[i + 2]))) {
      out += char(std::stoi(s.substr(i + 1, 2), nullptr, 16));
      i += 2;
    } else {
      out += s[i];
    }
  }
  return out;
}

WebRequest parse(const std::string& text) {
  WebRequest r;
  r.client = "127.0.0.1";
  const size_t head_end = text.find("\r\n\r\n");
  const std::string head = text.substr(0, head_end);
  if (head_end != std::string::npos) r.body = text.substr(head_end + 4);
  size_t at = 0;
  bool first = true;
  while (at <= head.size()) {
    size_t end = head.find("\r\n", at);
    if (end == std::string::npos) end = head.size();
    const std::string line = head.substr(at, end - at);
    at = end + 2;
    if (first) {
      first = false;
      const size_t sp1 = line.find(' ');
      r.method = line.substr(0, sp1);
      if (sp1 == std::string::npos) continue;
      const size_t sp2 = line.find(' ', sp1 + 1);
      std::string target = line.substr(sp1 + 1, sp2 == std::string::npos ? std::string::npos : sp2 - sp1 - 1);
      const size_t q = target.find('?');
      if (q != std::string::npos) {
        std::string query = target.substr(q + 1);
        target.resize(q);
        size_t qa = 0;
        while (qa <= query.size()) {
          size_t amp = query.find('&', qa);
          if (amp == std::string::npos) amp = query.size();
          const std::string pair = query.substr(qa, amp - qa);
          const size_t eq = pair.find('=');
          r.query[decodePercent(pair.substr(0, eq))] = eq == std::string::npos ? "" : decodePercent(pair.substr(eq + 1));
          qa = amp + 1;
        }
      }
      r.path = decodePercent(target);
      continue;
    }
    const size_t colon = line.find(':');
    if (colon == std::string::npos) continue;
    std::string value = line.substr(colon + 1);
    while (!value.empty() && value.front() == ' ') value.erase(0, 1);
    r.headers[lower(line.substr(0, colon))] = value;
  }
  if (r.body.size() > 65536) r.body_too_large = true;
  return r;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static Harness* harness = new Harness;  // one server for the whole run (its threads stay)
  const WebRequest request = parse(std::string(reinterpret_cast<const char*>(data), size));
  const WebResponse response = harness->server.route(request);
  if (response.status < 100 || response.status > 599) __builtin_trap();
  if (response.stream == WebResponse::Stream::None && response.content_type == "application/json" && !response.body.empty()) {
    // Every JSON answer is JSON.
    if (json::parse(response.body, nullptr, false).is_discarded()) __builtin_trap();
  }
  return 0;
}
