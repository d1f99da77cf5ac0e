#include "daemon/web_server.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>

#include <cctype>
#include <cmath>
#include <cstring>
#include <random>
#include <sstream>
#include <stdexcept>

#include <microhttpd.h>

#include "daemon/web_assets.h"

namespace diminish::daemon {

using nlohmann::json;

namespace {

WebResponse jsonResponse(int status, const json& body) {
  WebResponse r;
  r.status = status;
  // Replace, not throw: an error may quote what the client sent (an Origin header, a name), and
  // that need not be UTF-8.
  r.body = body.dump(-1, ' ', false, json::error_handler_t::replace) + "\n";
  return r;
}

WebResponse errorResponse(int status, const std::string& error) { return jsonResponse(status, {{"ok", false}, {"error", error}}); }

// Compares without leaking, through its time, how much of a guess was right.
bool sameSecret(const std::string& guess, const std::string& secret) {
  if (secret.empty() || guess.size() != secret.size()) return false;
  unsigned char differ = 0;
  for (size_t i = 0; i < secret.size(); ++i) differ |= static_cast<unsigned char>(guess[i] ^ secret[i]);
  return differ == 0;
}

std::string header(const WebRequest& request, const std::string& name) {
  const auto it = request.headers.find(name);
  return it == request.headers.end() ? std::string() : it->second;
}

std::string cookie(const WebRequest& request, const std::string& name) {
  std::istringstream cookies(header(request, "cookie"));
  std::string part;
  while (std::getline(cookies, part, ';')) {
    const size_t start = part.find_first_not_of(' ');
    if (start == std::string::npos) continue;
    part.erase(0, start);
    if (part.compare(0, name.size() + 1, name + "=") == 0) return part.substr(name.size() + 1);
  }
  return {};
}

const char* kSessionCookie = "diminish_session";

// A model or snapshot name as the control protocol takes it (docs/protocol.md).
bool plainName(const std::string& name) {
  if (name.empty() || name.size() > 96 || name[0] == '.') return false;
  for (char c : name)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '_' || c == '-')) return false;
  return true;
}

}  // namespace

// ---- health and metrics ----

std::pair<int, json> healthOf(const json& status) {
  json why = json::array();
  if (status.contains("degraded") && status["degraded"].is_array())
    for (const json& condition : status["degraded"]) why.push_back(condition);
  const bool camera = status.contains("source") && status["source"].value("open", false);
  if (!camera && why.empty()) why.push_back("no-camera");
  const bool ready = why.empty();
  json body = {{"ready", ready}, {"state", status.value("state", "unknown")}, {"degraded", why}};
  if (status.contains("reasons")) body["reasons"] = status["reasons"];
  return {ready ? 200 : 503, body};
}

std::string prometheusMetrics(const json& status) {
  std::ostringstream out;
  auto metric = [&](const char* name, const char* type, const char* help, double value, const std::string& labels = {}) {
    out << "# HELP " << name << " " << help << "\n# TYPE " << name << " " << type << "\n"
        << name << labels << " " << (std::isfinite(value) ? value : 0.0) << "\n";
  };
  auto number = [](const json& object, const char* key) {
    return object.is_object() && object.contains(key) && object[key].is_number() ? object[key].get<double>() : 0.0;
  };
  const json source = status.value("source", json::object());
  const json latency = source.value("latency", json::object());
  const json web = status.value("web", json::object());
  const json memory = status.value("memory", json::object());
  out.precision(10);
  metric("diminish_up", "gauge", "1 while the daemon answers", 1);
  metric("diminish_ready", "gauge", "1 when /healthz says ready", healthOf(status).first == 200 ? 1 : 0);
  out << "# HELP diminish_state The daemon's state (1 for the current one)\n# TYPE diminish_state gauge\n";
  const std::string state = status.value("state", "unknown");
  for (const char* s : {"idle", "capturing", "building", "ready", "diminishing", "calibrating"})
    out << "diminish_state{state=\"" << s << "\"} " << (state == s ? 1 : 0) << "\n";
  out << "# HELP diminish_degraded Degraded conditions in force (1 each)\n# TYPE diminish_degraded gauge\n";
  for (const char* c : {"no-camera", "tracking-lost", "gpu-unavailable", "storage-error", "output-error"}) {
    bool active = false;
    if (status.contains("degraded") && status["degraded"].is_array())
      for (const json& d : status["degraded"]) active = active || (d.is_string() && d.get<std::string>() == c);
    out << "diminish_degraded{condition=\"" << c << "\"} " << (active ? 1 : 0) << "\n";
  }
  metric("diminish_frames_read_total", "counter", "Frames read from the camera", number(source, "frames_read"));
  metric("diminish_frames_processed_total", "counter", "Frames through the frame path", number(source, "frames_processed"));
  metric("diminish_frames_dropped_total", "counter", "Frames the frame path was too busy for (the freshest won)",
         number(source, "frames_dropped"));
  metric("diminish_frames_diminished_total", "counter", "Frames output with the ROIs diminished",
         number(source, "frames_diminished"));
  metric("diminish_frames_lost_total", "counter", "Frames while diminishing without a pose (passed through)",
         number(source, "frames_lost"));
  metric("diminish_relocalizations_total", "counter", "Poses found again from the keyframes", number(source, "relocalizations"));
  metric("diminish_frame_rate", "gauge", "Frames processed per second, over the last seconds", number(source, "frame_rate"));
  out << "# HELP diminish_frame_latency_ms Frame-path time per frame over the last frames\n"
         "# TYPE diminish_frame_latency_ms gauge\n"
      << "diminish_frame_latency_ms{quantile=\"0.5\"} " << number(latency, "p50_ms") << "\n"
      << "diminish_frame_latency_ms{quantile=\"0.99\"} " << number(latency, "p99_ms") << "\n"
      << "diminish_frame_latency_ms{quantile=\"1\"} " << number(latency, "max_ms") << "\n";
  metric("diminish_texture_bytes", "gauge", "Keyframe texture memory of the renderer", number(source, "texture_bytes"));
  metric("diminish_resident_bytes", "gauge", "Resident memory of the daemon", number(memory, "rss_bytes"));
  metric("diminish_heap_in_use_bytes", "gauge", "Heap in live blocks (RSS growing while this stays flat is not a leak)",
         number(memory, "heap_in_use_bytes"));
  metric("diminish_clients", "gauge", "Control socket connections", status.value("clients", 0.0));
  metric("diminish_web_streams", "gauge", "Preview and event streams open", number(web, "streams"));
  metric("diminish_web_refused_total", "counter", "HTTP requests refused (limits, credential, origin)", number(web, "refused"));
  metric("diminish_uptime_seconds", "counter", "Seconds since the daemon started", status.value("uptime_s", 0.0));
  return out.str();
}

// ---- the server ----

WebServer::WebServer(WebLimits limits, Hooks hooks, PreviewFeed& preview, std::string token)
    : limits_(limits), hooks_(std::move(hooks)), preview_(preview), token_(std::move(token)) {}

WebServer::~WebServer() { stop(); }

std::optional<WebServer::ListenAddress> WebServer::parseListen(const std::string& listen, std::string& error) {
  const size_t colon = listen.rfind(':');
  if (colon == std::string::npos || colon == 0 || colon + 1 == listen.size()) {
    error = "web.listen is HOST:PORT (127.0.0.1:8080), not '" + listen + "'";
    return std::nullopt;
  }
  std::string host = listen.substr(0, colon);
  const std::string port_text = listen.substr(colon + 1);
  if (port_text.size() > 5 || port_text.find_first_not_of("0123456789") != std::string::npos || std::stoi(port_text) > 65535) {
    error = "web.listen: the port must be 0..65535, not '" + port_text + "'";
    return std::nullopt;
  }
  if (host == "localhost") host = "127.0.0.1";
  in_addr address{};
  if (inet_pton(AF_INET, host.c_str(), &address) != 1) {
    error = "web.listen: '" + host + "' is not an IPv4 address (or localhost)";
    return std::nullopt;
  }
  ListenAddress result;
  result.ipv4 = address.s_addr;
  result.port = uint16_t(std::stoi(port_text));
  result.loopback = (ntohl(address.s_addr) >> 24) == 127;
  result.text = host;
  return result;
}

std::string WebServer::url() const { return "http://" + host_ + ":" + std::to_string(port_) + "/"; }

bool WebServer::authorized(const WebRequest& request) const {
  if (token_.empty()) return true;  // loopback only (start() refuses anything else)
  const std::string auth = header(request, "authorization");
  if (auth.rfind("Bearer ", 0) == 0 && sameSecret(auth.substr(7), token_)) return true;
  const std::string session = cookie(request, kSessionCookie);
  if (session.empty()) return false;
  std::lock_guard lock(mutex_);
  for (const std::string& s : sessions_)
    if (sameSecret(session, s)) return true;
  return false;
}

bool WebServer::allowRate(const std::string& client) {
  const auto now = std::chrono::steady_clock::now();
  std::lock_guard lock(mutex_);
  if (buckets_.size() > 1024) buckets_.clear();  // many addresses: start over rather than grow
  Bucket& b = buckets_[client];
  if (b.at == std::chrono::steady_clock::time_point{}) b.tokens = limits_.requests_burst;
  else b.tokens = std::min(limits_.requests_burst, b.tokens + limits_.requests_per_s * std::chrono::duration<double>(now - b.at).count());
  b.at = now;
  if (b.tokens < 1) return false;
  b.tokens -= 1;
  return true;
}

// A state change must come from the page itself: a browser names the page that sent a request
// in Origin (and Sec-Fetch-Site), and a form on another site cannot send application/json.
std::optional<std::string> WebServer::csrfProblem(const WebRequest& request) const {
  const std::string origin = header(request, "origin"), host = header(request, "host");
  if (!origin.empty() && origin != "http://" + host) return "cross-origin request refused (Origin " + origin + ")";
  const std::string site = header(request, "sec-fetch-site");
  if (!site.empty() && site != "same-origin" && site != "none") return "cross-site request refused (Sec-Fetch-Site " + site + ")";
  if (header(request, "content-type").rfind("application/json", 0) != 0) return "the body must be application/json";
  return std::nullopt;
}

std::string WebServer::newSession() {
  std::random_device random;
  std::ostringstream id;
  for (int i = 0; i < 4; ++i) id << std::hex << random();
  std::lock_guard lock(mutex_);
  sessions_.push_back(id.str());
  while (sessions_.size() > limits_.max_sessions) sessions_.pop_front();
  return sessions_.back();
}

WebResponse WebServer::login(const WebRequest& request) {
  json body = json::parse(request.body, nullptr, false);
  if (body.is_discarded() || !body.is_object() || !body.contains("token") || !body["token"].is_string())
    return errorResponse(400, "the body is {\"token\": \"...\"}");
  if (token_.empty()) return jsonResponse(200, {{"ok", true}, {"data", {{"credential", false}}}});
  if (!sameSecret(body["token"].get<std::string>(), token_)) {
    ++refused_;
    return errorResponse(401, "wrong credential");
  }
  WebResponse r = jsonResponse(200, {{"ok", true}, {"data", {{"credential", true}}}});
  r.headers.emplace_back("Set-Cookie", std::string(kSessionCookie) + "=" + newSession() + "; HttpOnly; SameSite=Strict; Path=/");
  return r;
}

WebResponse WebServer::command(const WebRequest& request) {
  json body = json::parse(request.body, nullptr, false);
  if (body.is_discarded()) return errorResponse(400, "malformed JSON");
  if (!body.is_object() || !body.contains("cmd") || !body["cmd"].is_string())
    return errorResponse(400, "the body is a request object with a string \"cmd\" (docs/protocol.md)");
  const std::string cmd = body["cmd"].get<std::string>();
  if (cmd == "subscribe" || cmd == "unsubscribe") return errorResponse(400, "over HTTP, events come from GET /api/events");
  if (!hooks_.command) return errorResponse(503, "no command handler");
  const json reply = hooks_.command(body);
  return jsonResponse(reply.value("ok", false) ? 200 : 422, reply);
}

WebResponse WebServer::route(const WebRequest& request) {
  if (!allowRate(request.client)) {
    ++refused_;
    WebResponse r = errorResponse(429, "too many requests");
    r.headers.emplace_back("Retry-After", "1");
    return r;
  }
  if (request.body_too_large) {
    ++refused_;
    return errorResponse(413, "the body is over " + std::to_string(limits_.max_body_bytes) + " bytes");
  }
  const std::string& path = request.path;
  const bool get = request.method == "GET" || request.method == "HEAD";
  const bool post = request.method == "POST";
  if (!get && !post) {
    WebResponse r = errorResponse(405, "method not allowed");
    r.headers.emplace_back("Allow", "GET, HEAD, POST");
    return r;
  }

  // Open to anyone who can connect: the page's files, health, metrics and the login itself.
  if (get && (path == "/" || findWebAsset(path))) {
    const WebAsset* asset = findWebAsset(path == "/" ? "/index.html" : path);
    if (!asset) return errorResponse(404, "not found");
    WebResponse r;
    r.content_type = std::string(asset->content_type);
    r.body.assign(reinterpret_cast<const char*>(asset->data), asset->size);
    r.headers.emplace_back("Cache-Control", "no-cache");
    return r;
  }
  if (get && path == "/healthz") {
    const json reply = hooks_.command ? hooks_.command({{"cmd", "status"}}) : json();
    if (!reply.value("ok", false)) return errorResponse(503, reply.value("error", "no status"));
    const auto [code, body] = healthOf(reply["data"]);
    return jsonResponse(code, body);
  }
  if (get && path == "/metrics") {
    const json reply = hooks_.command ? hooks_.command({{"cmd", "status"}}) : json();
    if (!reply.value("ok", false)) return errorResponse(503, reply.value("error", "no status"));
    WebResponse r;
    r.content_type = "text/plain; version=0.0.4; charset=utf-8";
    r.body = prometheusMetrics(reply["data"]);
    return r;
  }
  if (post && path == "/api/login") {
    if (const auto problem = csrfProblem(request)) {
      ++refused_;
      return errorResponse(403, *problem);
    }
    return login(request);
  }
  if (path.rfind("/api/", 0) != 0) return errorResponse(404, "not found");

  // Everything else needs the credential (when one is configured).
  if (!authorized(request)) {
    ++refused_;
    WebResponse r = errorResponse(401, "a credential is needed: log in on the page, or send Authorization: Bearer TOKEN");
    r.headers.emplace_back("WWW-Authenticate", "Bearer");
    return r;
  }
  if (post) {
    if (const auto problem = csrfProblem(request)) {
      ++refused_;
      return errorResponse(403, *problem);
    }
    if (path == "/api/command") return command(request);
    return errorResponse(404, "not found");
  }
  if (path == "/api/session") return jsonResponse(200, {{"ok", true}, {"data", {{"credential", !token_.empty()}}}});
  if (path == "/api/status" || path == "/api/models" || path == "/api/config") {
    const char* cmd = path == "/api/status" ? "status" : path == "/api/models" ? "model.list" : "config.get";
    const json reply = hooks_.command ? hooks_.command({{"cmd", cmd}}) : json({{"ok", false}, {"error", "no command handler"}});
    return jsonResponse(reply.value("ok", false) ? 200 : 503, reply);
  }
  if (path == "/api/log") {
    json lines = json::array();
    if (hooks_.log_lines)
      for (const std::string& line : hooks_.log_lines()) lines.push_back(line);
    return jsonResponse(200, {{"ok", true}, {"data", {{"lines", lines}}}});
  }
  if (path == "/api/events" || path == "/api/preview.mjpeg" || path == "/api/preview.jpg") {
    const auto view_it = request.query.find("view");
    const std::string view_name = view_it == request.query.end() ? "output" : view_it->second;
    const std::optional<PreviewView> view = previewViewNamed(view_name);
    if (!view) return errorResponse(400, "view is output, input, ibr or mask");
    WebResponse r;
    r.view = *view;
    r.headers.emplace_back("Cache-Control", "no-store");
    if (path == "/api/events") {
      r.stream = WebResponse::Stream::Events;
      r.content_type = "text/event-stream";
    } else if (path == "/api/preview.mjpeg") {
      r.stream = WebResponse::Stream::Preview;
      r.content_type = "multipart/x-mixed-replace; boundary=frame";
    } else {
      // One fresh frame: watch the view until the encoder has one from now on.
      PreviewFeed::Watch watch(preview_, *view);
      uint64_t seen = preview_.sequence(*view);
      const Jpeg jpeg = preview_.waitNewer(*view, seen, std::chrono::seconds(3));
      if (!jpeg) return errorResponse(503, std::string("no ") + toString(*view) + " frame in 3 s (is the camera delivering?)");
      r.content_type = "image/jpeg";
      r.body.assign(jpeg->begin(), jpeg->end());
    }
    return r;
  }
  const std::string models = "/api/models/", thumb = "/thumbnail.jpg", snapshots = "/api/snapshots/";
  if (path.rfind(models, 0) == 0 && path.size() > models.size() + thumb.size() &&
      path.compare(path.size() - thumb.size(), thumb.size(), thumb) == 0) {
    const std::string name = path.substr(models.size(), path.size() - models.size() - thumb.size());
    if (!plainName(name)) return errorResponse(400, "a model name is made of letters, digits, '.', '_' and '-'");
    const std::optional<std::string> jpeg = hooks_.thumbnail ? hooks_.thumbnail(name) : std::nullopt;
    if (!jpeg) return errorResponse(404, "no model '" + name + "' (or it has no keyframe)");
    WebResponse r;
    r.content_type = "image/jpeg";
    r.body = *jpeg;
    return r;
  }
  if (path.rfind(snapshots, 0) == 0) {
    const std::string file = path.substr(snapshots.size());
    if (!plainName(file) || file.size() < 5 || file.compare(file.size() - 4, 4, ".png") != 0)
      return errorResponse(400, "a snapshot file is NAME-input.png or NAME-output.png");
    const std::optional<std::string> png = hooks_.snapshot ? hooks_.snapshot(file) : std::nullopt;
    if (!png) return errorResponse(404, "no snapshot file '" + file + "'");
    WebResponse r;
    r.content_type = "image/png";
    r.body = *png;
    r.headers.emplace_back("Content-Disposition", "attachment; filename=\"" + file + "\"");
    return r;
  }
  return errorResponse(404, "not found");
}

void WebServer::broadcast(const json& event) {
  const std::string line = "data: " + event.dump(-1, ' ', false, json::error_handler_t::replace) + "\n\n";  // a path in a message need not be UTF-8
  {
    std::lock_guard lock(mutex_);
    for (auto& [id, queue] : event_queues_) {
      queue->lines.push_back(line);
      // A reader this far behind skips the oldest: the page asks for the status again.
      while (queue->lines.size() > 256) {
        queue->lines.pop_front();
        queue->dropped = true;
      }
    }
  }
  events_cv_.notify_all();
}

// ---- the transport: libmicrohttpd ----

// What one connection's request holds between libmicrohttpd's calls.
struct WebServer::StreamContext {
  WebServer* server = nullptr;
  WebResponse::Stream kind = WebResponse::Stream::None;
  PreviewView view = PreviewView::Output;
  std::unique_ptr<PreviewFeed::Watch> watch;
  uint64_t seen = 0;
  std::string pending;  // bytes of the current part not yet handed to libmicrohttpd
  size_t pending_at = 0;
  uint64_t queue_id = 0;
  std::shared_ptr<EventQueue> queue;
  std::chrono::steady_clock::time_point last_write = std::chrono::steady_clock::now();
  ~StreamContext() {
    if (queue) {
      std::lock_guard lock(server->mutex_);
      server->event_queues_.erase(queue_id);
    }
    --server->streams_;
  }
};

struct WebTransport {
  struct Pending {
    WebRequest request;
  };

  static MHD_Result collectHeader(void* cls, MHD_ValueKind, const char* key, const char* value) {
    auto* request = static_cast<WebRequest*>(cls);
    std::string name = key ? key : "";
    for (char& c : name) c = char(std::tolower(static_cast<unsigned char>(c)));
    request->headers[name] = value ? value : "";
    return MHD_YES;
  }
  static MHD_Result collectQuery(void* cls, MHD_ValueKind, const char* key, const char* value) {
    static_cast<WebRequest*>(cls)->query[key ? key : ""] = value ? value : "";
    return MHD_YES;
  }

  // Blocks (thread per connection) until the stream has bytes, or ends it.
  static ssize_t readStream(void* cls, uint64_t, char* buf, size_t max) {
    auto* s = static_cast<WebServer::StreamContext*>(cls);
    WebServer& server = *s->server;
    while (s->pending_at >= s->pending.size()) {
      if (server.stopping_) return MHD_CONTENT_READER_END_OF_STREAM;
      s->pending.clear();
      s->pending_at = 0;
      if (s->kind == WebResponse::Stream::Preview) {
        const Jpeg jpeg = server.preview_.waitNewer(s->view, s->seen, std::chrono::milliseconds(500));
        if (server.stopping_ || server.preview_.stopped()) return MHD_CONTENT_READER_END_OF_STREAM;
        if (!jpeg) continue;
        s->pending = "--frame\r\nContent-Type: image/jpeg\r\nContent-Length: " + std::to_string(jpeg->size()) + "\r\n\r\n";
        s->pending.append(jpeg->begin(), jpeg->end());
        s->pending += "\r\n";
      } else {
        std::unique_lock lock(server.mutex_);
        server.events_cv_.wait_for(lock, std::chrono::milliseconds(500),
                                   [&] { return server.stopping_ || !s->queue->lines.empty(); });
        if (server.stopping_) return MHD_CONTENT_READER_END_OF_STREAM;
        if (s->queue->dropped) {
          s->queue->dropped = false;
          s->pending += "data: {\"type\":\"events.dropped\"}\n\n";
        }
        while (!s->queue->lines.empty()) {
          s->pending += s->queue->lines.front();
          s->queue->lines.pop_front();
        }
        // A comment now and then: a browser that went away is found by the failed write.
        if (s->pending.empty() && std::chrono::steady_clock::now() - s->last_write > std::chrono::seconds(10))
          s->pending = ": keep-alive\n\n";
      }
    }
    const size_t n = std::min(max, s->pending.size() - s->pending_at);
    std::memcpy(buf, s->pending.data() + s->pending_at, n);
    s->pending_at += n;
    s->last_write = std::chrono::steady_clock::now();
    return ssize_t(n);
  }
  static void freeStream(void* cls) { delete static_cast<WebServer::StreamContext*>(cls); }

  static MHD_Result answer(void* cls, MHD_Connection* connection, const char* url, const char* method, const char*,
                           const char* upload_data, size_t* upload_data_size, void** con_cls) {
    auto* server = static_cast<WebServer*>(cls);
    auto* pending = static_cast<Pending*>(*con_cls);
    if (!pending) {
      pending = new Pending;
      *con_cls = pending;
      WebRequest& r = pending->request;
      r.method = method ? method : "";
      r.path = url ? url : "";
      MHD_get_connection_values(connection, MHD_HEADER_KIND, &collectHeader, &r);
      MHD_get_connection_values(connection, MHD_GET_ARGUMENT_KIND, &collectQuery, &r);
      if (const MHD_ConnectionInfo* info = MHD_get_connection_info(connection, MHD_CONNECTION_INFO_CLIENT_ADDRESS);
          info && info->client_addr && info->client_addr->sa_family == AF_INET) {
        char text[INET_ADDRSTRLEN] = {};
        inet_ntop(AF_INET, &reinterpret_cast<const sockaddr_in*>(info->client_addr)->sin_addr, text, sizeof text);
        r.client = text;
      }
      const auto length = r.headers.find("content-length");
      if (length != r.headers.end() && (length->second.size() > 12 || std::strtoull(length->second.c_str(), nullptr, 10) >
                                                                           server->limits_.max_body_bytes))
        r.body_too_large = true;
      return MHD_YES;
    }
    WebRequest& r = pending->request;
    if (*upload_data_size > 0) {
      if (r.body.size() + *upload_data_size > server->limits_.max_body_bytes) r.body_too_large = true;
      else r.body.append(upload_data, *upload_data_size);
      *upload_data_size = 0;
      return MHD_YES;
    }
    WebResponse response;
    try {
      response = server->route(r);
    } catch (const std::exception& e) {
      response = errorResponse(500, std::string("internal error: ") + e.what());
    }
    MHD_Response* mhd = nullptr;
    if (response.stream != WebResponse::Stream::None) {
      if (server->streams_.fetch_add(1) >= server->limits_.max_streams) {
        --server->streams_;
        ++server->refused_;
        response = errorResponse(503, "too many streams open (" + std::to_string(server->limits_.max_streams) + ")");
      } else {
        auto* s = new WebServer::StreamContext;
        s->server = server;
        s->kind = response.stream;
        s->view = response.view;
        if (s->kind == WebResponse::Stream::Preview) {
          s->watch = std::make_unique<PreviewFeed::Watch>(server->preview_, s->view);
          s->seen = server->preview_.sequence(s->view);
        } else {
          s->queue = std::make_shared<WebServer::EventQueue>();
          std::lock_guard lock(server->mutex_);
          s->queue_id = server->next_queue_++;
          server->event_queues_[s->queue_id] = s->queue;
          s->queue->lines.push_back("retry: 2000\n\n");
        }
        mhd = MHD_create_response_from_callback(MHD_SIZE_UNKNOWN, 64 * 1024, &readStream, s, &freeStream);
        if (!mhd) {
          delete s;
          return MHD_NO;
        }
      }
    }
    if (!mhd) {
      mhd = MHD_create_response_from_buffer(response.body.size(), response.body.data(), MHD_RESPMEM_MUST_COPY);
      if (!mhd) return MHD_NO;
    }
    MHD_add_response_header(mhd, "Content-Type", response.content_type.c_str());
    MHD_add_response_header(mhd, "X-Content-Type-Options", "nosniff");
    MHD_add_response_header(mhd, "X-Frame-Options", "DENY");
    MHD_add_response_header(mhd, "Content-Security-Policy",
                            "default-src 'self'; img-src 'self' blob: data:; style-src 'self'; script-src 'self'; frame-ancestors 'none'");
    for (const auto& [name, value] : response.headers) MHD_add_response_header(mhd, name.c_str(), value.c_str());
    const MHD_Result queued = MHD_queue_response(connection, unsigned(response.status), mhd);
    MHD_destroy_response(mhd);
    return queued;
  }

  static void completed(void*, MHD_Connection*, void** con_cls, MHD_RequestTerminationCode) {
    delete static_cast<Pending*>(*con_cls);
    *con_cls = nullptr;
  }
};

void WebServer::start(const std::string& listen) {
  std::string error;
  const std::optional<ListenAddress> address = parseListen(listen, error);
  if (!address) throw std::runtime_error(error);
  if (!address->loopback && token_.empty())
    throw std::runtime_error("web.listen " + listen + " is not a loopback address: set web.token_file to a credential first (docs/web.md)");
  sockaddr_in bind_to{};
  bind_to.sin_family = AF_INET;
  bind_to.sin_port = htons(address->port);
  bind_to.sin_addr.s_addr = address->ipv4;
  mhd_ = MHD_start_daemon(MHD_USE_THREAD_PER_CONNECTION | MHD_USE_INTERNAL_POLLING_THREAD, address->port, nullptr, nullptr,
                          &WebTransport::answer, this, MHD_OPTION_SOCK_ADDR, reinterpret_cast<sockaddr*>(&bind_to),
                          MHD_OPTION_CONNECTION_LIMIT, limits_.max_connections, MHD_OPTION_PER_IP_CONNECTION_LIMIT,
                          limits_.max_per_client, MHD_OPTION_CONNECTION_TIMEOUT, limits_.idle_timeout_s,
                          MHD_OPTION_CONNECTION_MEMORY_LIMIT, limits_.max_header_bytes, MHD_OPTION_NOTIFY_COMPLETED,
                          &WebTransport::completed, nullptr, MHD_OPTION_END);
  if (!mhd_) throw std::runtime_error("web.listen " + listen + ": cannot listen (" + std::strerror(errno) + "; is the port in use?)");
  const MHD_DaemonInfo* info = MHD_get_daemon_info(mhd_, MHD_DAEMON_INFO_BIND_PORT);
  port_ = info ? info->port : address->port;
  host_ = address->text;
}

void WebServer::stop() {
  stopping_ = true;
  events_cv_.notify_all();
  if (mhd_) {
    MHD_stop_daemon(mhd_);
    mhd_ = nullptr;
  }
}

}  // namespace diminish::daemon
