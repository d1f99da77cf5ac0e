// daemon/web_server.h without the network: route() for the page's files, the credential, the
// same-origin check, the limits and the command hand-over; healthOf and prometheusMetrics on
// status objects. The transport (libmicrohttpd) is tried against the daemon in
// tests/integration/test_daemon_web.cpp.
#include <regex>
#include <sstream>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "daemon/web_server.h"

using namespace diminish::daemon;
using nlohmann::json;

namespace {

struct Fixture {
  PreviewFeed preview{15};
  std::vector<json> commands;  // what reached the command hook
  json reply = {{"ok", true}, {"data", {{"state", "ready"}}}};
  WebServer server;

  explicit Fixture(std::string token = "", WebLimits limits = {})
      : server(limits, hooks(), preview, std::move(token)) {}

  WebServer::Hooks hooks() {
    WebServer::Hooks h;
    h.command = [this](const json& request) {
      commands.push_back(request);
      return reply;
    };
    h.log_lines = [] { return std::vector<std::string>{"first", "second"}; };
    h.snapshot = [](const std::string& file) -> std::optional<std::string> {
      if (file == "last-output.png") return std::string("PNG");
      return std::nullopt;
    };
    return h;
  }
};

WebRequest get(const std::string& path) {
  WebRequest r;
  r.method = "GET";
  r.path = path;
  r.client = "127.0.0.1";
  r.headers["host"] = "127.0.0.1:8080";
  return r;
}

WebRequest post(const std::string& path, const std::string& body) {
  WebRequest r = get(path);
  r.method = "POST";
  r.body = body;
  r.headers["content-type"] = "application/json";
  r.headers["origin"] = "http://127.0.0.1:8080";
  return r;
}

json bodyOf(const WebResponse& r) { return json::parse(r.body); }

}  // namespace

TEST(WebServer, ServesThePageAndOnlyItsOwnFiles) {
  Fixture f;
  const WebResponse page = f.server.route(get("/"));
  EXPECT_EQ(page.status, 200);
  EXPECT_EQ(page.content_type, "text/html; charset=utf-8");
  EXPECT_NE(page.body.find("diminish setup"), std::string::npos);
  EXPECT_EQ(f.server.route(get("/app.js")).status, 200);
  EXPECT_EQ(f.server.route(get("/style.css")).content_type, "text/css; charset=utf-8");
  for (const char* path : {"/../../etc/passwd", "/etc/passwd", "/index.html/..", "//index.html", "/%2e%2e/x", "/api/../index.html"})
    EXPECT_EQ(f.server.route(get(path)).status, 404) << path;
  EXPECT_TRUE(f.commands.empty());
}

TEST(WebServer, ACommandGoesToTheCommandHandlerAndItsReplyComesBack) {
  Fixture f;
  const WebResponse ok = f.server.route(post("/api/command", R"({"cmd":"model.save","name":"kitchen"})"));
  EXPECT_EQ(ok.status, 200);
  ASSERT_EQ(f.commands.size(), 1u);
  EXPECT_EQ(f.commands[0], json({{"cmd", "model.save"}, {"name", "kitchen"}}));
  EXPECT_EQ(bodyOf(ok)["data"]["state"], "ready");

  f.reply = {{"ok", false}, {"error", "saving 'kitchen': No space left on device"}};
  const WebResponse refused = f.server.route(post("/api/command", R"({"cmd":"model.save","name":"kitchen"})"));
  EXPECT_EQ(refused.status, 422);
  EXPECT_EQ(bodyOf(refused)["error"], "saving 'kitchen': No space left on device");
}

TEST(WebServer, MalformedRequestsAreRefusedBeforeTheHandler) {
  Fixture f;
  for (const char* body : {"", "{", "[1,2]", R"({"cmd":7})", R"({"name":"x"})", "1e999", R"({"cmd":"status"} trailing)"}) {
    const WebResponse r = f.server.route(post("/api/command", body));
    EXPECT_EQ(r.status, 400) << body;
    EXPECT_FALSE(bodyOf(r)["ok"].get<bool>()) << body;
  }
  EXPECT_EQ(f.server.route(post("/api/command", R"({"cmd":"subscribe"})")).status, 400) << "events are /api/events";
  EXPECT_TRUE(f.commands.empty());
}

TEST(WebServer, AStateChangeFromAnotherOriginIsRefused) {
  Fixture f;
  WebRequest other = post("/api/command", R"({"cmd":"capture.start"})");
  other.headers["origin"] = "http://evil.example";
  EXPECT_EQ(f.server.route(other).status, 403);
  WebRequest site = post("/api/command", R"({"cmd":"capture.start"})");
  site.headers.erase("origin");
  site.headers["sec-fetch-site"] = "cross-site";
  EXPECT_EQ(f.server.route(site).status, 403);
  WebRequest form = post("/api/command", R"({"cmd":"capture.start"})");
  form.headers["content-type"] = "application/x-www-form-urlencoded";  // what a form on another page can send
  EXPECT_EQ(f.server.route(form).status, 403);
  EXPECT_TRUE(f.commands.empty());
  EXPECT_EQ(f.server.requestsRefused(), 3u);
  // A client that is no browser sends no Origin: it passes (the credential is its check).
  WebRequest tool = post("/api/command", R"({"cmd":"capture.start"})");
  tool.headers.erase("origin");
  EXPECT_EQ(f.server.route(tool).status, 200);
}

// Found by fuzz_web_request: the refusal quoted the Origin header, and JSON of bytes that are
// not UTF-8 threw (the transport would have answered 500 instead of 403).
TEST(WebServer, ARefusalQuotingBytesThatAreNotUtf8IsStillJson) {
  Fixture f;
  WebRequest other = post("/api/command", R"({"cmd":"capture.start"})");
  other.headers["origin"] = "http://\xff\xfe.example";
  const WebResponse r = f.server.route(other);
  EXPECT_EQ(r.status, 403);
  EXPECT_FALSE(json::parse(r.body)["ok"].get<bool>());
}

TEST(WebServer, WithACredentialEveryApiRequestNeedsIt) {
  Fixture f("correct horse battery");
  EXPECT_EQ(f.server.route(get("/")).status, 200) << "the page itself loads, to show the login";
  EXPECT_EQ(f.server.route(get("/api/status")).status, 401);
  EXPECT_EQ(f.server.route(get("/api/preview.jpg")).status, 401);
  EXPECT_EQ(f.server.route(post("/api/command", R"({"cmd":"diminish.on"})")).status, 401);
  EXPECT_TRUE(f.commands.empty());

  WebRequest bearer = get("/api/status");
  bearer.headers["authorization"] = "Bearer correct horse battery";
  EXPECT_EQ(f.server.route(bearer).status, 200);
  bearer.headers["authorization"] = "Bearer correct horse batterz";
  EXPECT_EQ(f.server.route(bearer).status, 401);

  EXPECT_EQ(f.server.route(post("/api/login", R"({"token":"wrong"})")).status, 401);
  const WebResponse login = f.server.route(post("/api/login", R"({"token":"correct horse battery"})"));
  ASSERT_EQ(login.status, 200);
  std::string cookie;
  for (const auto& [name, value] : login.headers)
    if (name == "Set-Cookie") cookie = value.substr(0, value.find(';'));
  ASSERT_EQ(cookie.rfind("diminish_session=", 0), 0u) << cookie;
  EXPECT_NE(login.headers.front().second.find("HttpOnly"), std::string::npos);
  EXPECT_NE(login.headers.front().second.find("SameSite=Strict"), std::string::npos);
  WebRequest with_cookie = post("/api/command", R"({"cmd":"diminish.on"})");
  with_cookie.headers["cookie"] = "other=1; " + cookie;
  EXPECT_EQ(f.server.route(with_cookie).status, 200);
  with_cookie.headers["cookie"] = "diminish_session=forged";
  EXPECT_EQ(f.server.route(with_cookie).status, 401);
  ASSERT_EQ(f.commands.size(), 2u);  // the bearer's status and the cookie's diminish.on, nothing else
  EXPECT_EQ(f.commands[0]["cmd"], "status");
  EXPECT_EQ(f.commands[1]["cmd"], "diminish.on");
}

TEST(WebServer, TheRequestRateOfOneAddressIsBounded) {
  WebLimits limits;
  limits.requests_burst = 5;
  limits.requests_per_s = 0.001;  // no refill within the test: the count decides
  Fixture f("", limits);
  for (int i = 0; i < 5; ++i) EXPECT_EQ(f.server.route(get("/api/log")).status, 200) << i;
  const WebResponse over = f.server.route(get("/api/log"));
  EXPECT_EQ(over.status, 429);
  WebRequest elsewhere = get("/api/log");
  elsewhere.client = "192.0.2.7";
  EXPECT_EQ(f.server.route(elsewhere).status, 200) << "another address has its own budget";
}

TEST(WebServer, AnOversizedBodyIsRefused) {
  Fixture f;
  WebRequest big = post("/api/command", R"({"cmd":"status"})");
  big.body_too_large = true;  // the transport sets it past max_body_bytes
  EXPECT_EQ(f.server.route(big).status, 413);
  EXPECT_TRUE(f.commands.empty());
}

TEST(WebServer, SnapshotsAndThumbnailsAreNamedNeverPaths) {
  Fixture f;
  EXPECT_EQ(f.server.route(get("/api/snapshots/last-output.png")).status, 200);
  EXPECT_EQ(f.server.route(get("/api/snapshots/last-output.png")).content_type, "image/png");
  EXPECT_EQ(f.server.route(get("/api/snapshots/none-output.png")).status, 404);
  for (const char* path : {"/api/snapshots/../models/x.t3dm", "/api/snapshots/.hidden.png", "/api/snapshots/a/b.png",
                           "/api/models/../../etc/thumbnail.jpg", "/api/models/a%2Fb/thumbnail.jpg"})
    EXPECT_EQ(f.server.route(get(path)).status, 400) << path;
}

TEST(WebServer, StreamsAreAnsweredAsStreams) {
  Fixture f;
  const WebResponse events = f.server.route(get("/api/events"));
  EXPECT_EQ(events.stream, WebResponse::Stream::Events);
  EXPECT_EQ(events.content_type, "text/event-stream");
  WebRequest ibr = get("/api/preview.mjpeg");
  ibr.query["view"] = "ibr";
  const WebResponse preview = f.server.route(ibr);
  EXPECT_EQ(preview.stream, WebResponse::Stream::Preview);
  EXPECT_EQ(preview.view, PreviewView::Ibr);
  ibr.query["view"] = "depth";
  EXPECT_EQ(f.server.route(ibr).status, 400);
}

TEST(WebServer, LanAddressesNeedACredential) {
  std::string error;
  const auto loopback = WebServer::parseListen("127.0.0.1:8080", error);
  ASSERT_TRUE(loopback);
  EXPECT_TRUE(loopback->loopback);
  EXPECT_EQ(loopback->port, 8080);
  EXPECT_TRUE(WebServer::parseListen("localhost:0", error)->loopback);
  EXPECT_FALSE(WebServer::parseListen("0.0.0.0:8080", error)->loopback);
  for (const char* bad : {"8080", ":8080", "127.0.0.1:", "127.0.0.1:65536", "127.0.0.1:-1", "example.com:80", "127.0.0.1:8o"})
    EXPECT_FALSE(WebServer::parseListen(bad, error)) << bad;
  Fixture f;
  try {
    f.server.start("0.0.0.0:0");
    FAIL() << "listened on the LAN without a credential";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("web.token_file"), std::string::npos) << e.what();
  }
}

TEST(WebHealth, ReadyOnlyWithACameraAndNothingDegraded) {
  json status = {{"state", "diminishing"}, {"degraded", json::array()}, {"source", {{"open", true}}}};
  EXPECT_EQ(healthOf(status).first, 200);
  status["degraded"] = {"tracking-lost"};
  status["reasons"] = {{"tracking-lost", "relocalizing against the keyframes"}};
  const auto [code, body] = healthOf(status);
  EXPECT_EQ(code, 503);
  EXPECT_EQ(body["degraded"], json({"tracking-lost"}));
  EXPECT_EQ(body["reasons"]["tracking-lost"], "relocalizing against the keyframes");
  status = {{"state", "idle"}, {"degraded", json::array()}, {"source", {{"open", false}}}};
  EXPECT_EQ(healthOf(status).first, 503);
  EXPECT_EQ(healthOf(status).second["degraded"], json({"no-camera"}));
}

TEST(WebMetrics, EverySampleHasItsHelpAndTypeAndAValue) {
  const json status = {{"state", "diminishing"},
                       {"degraded", {"output-error"}},
                       {"source",
                        {{"open", true}, {"frames_read", 120}, {"frames_processed", 118}, {"frames_dropped", 2},
                         {"frames_diminished", 90}, {"frames_lost", 7}, {"relocalizations", 3}, {"frame_rate", 29.5},
                         {"texture_bytes", 4866048}, {"latency", {{"p50_ms", 14.5}, {"p99_ms", 29.0}, {"max_ms", 31.0}}}}},
                       {"memory", {{"rss_bytes", 301989888}, {"heap_in_use_bytes", 160432128}, {"heap_free_bytes", 4096}}},
                       {"clients", 2},
                       {"web", {{"streams", 1}, {"refused", 4}}},
                       {"uptime_s", 61.5}};
  const std::string text = prometheusMetrics(status);
  const std::regex sample(R"(^([a-z_]+)(\{[a-z]+="[^"]*"\})? (-?[0-9.e+]+)$)");
  std::set<std::string> typed;
  std::map<std::string, std::string> values;
  std::istringstream lines(text);
  std::string line;
  while (std::getline(lines, line)) {
    if (line.rfind("# TYPE ", 0) == 0) {
      typed.insert(line.substr(7, line.find(' ', 7) - 7));
      continue;
    }
    if (line.rfind("# HELP ", 0) == 0) continue;
    std::smatch m;
    ASSERT_TRUE(std::regex_match(line, m, sample)) << "not a sample line: " << line;
    EXPECT_TRUE(typed.count(m[1])) << m[1] << " has no # TYPE before it";
    values[std::string(m[1]) + std::string(m[2])] = m[3];
  }
  EXPECT_EQ(values["diminish_frames_processed_total"], "118");
  EXPECT_EQ(values["diminish_frames_dropped_total"], "2");
  EXPECT_EQ(values["diminish_frames_lost_total"], "7");
  EXPECT_EQ(values["diminish_relocalizations_total"], "3");
  EXPECT_EQ(values["diminish_frame_rate"], "29.5");
  EXPECT_EQ(values["diminish_frame_latency_ms{quantile=\"0.99\"}"], "29");
  EXPECT_EQ(values["diminish_texture_bytes"], "4866048");
  EXPECT_EQ(values["diminish_resident_bytes"], "301989888");
  EXPECT_EQ(values["diminish_heap_in_use_bytes"], "160432128");
  EXPECT_EQ(values["diminish_state{state=\"diminishing\"}"], "1");
  EXPECT_EQ(values["diminish_state{state=\"idle\"}"], "0");
  EXPECT_EQ(values["diminish_degraded{condition=\"output-error\"}"], "1");
  EXPECT_EQ(values["diminish_ready"], "0");
  EXPECT_EQ(values["diminish_web_refused_total"], "4");
}
