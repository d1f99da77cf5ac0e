// The setup page's server inside diminishd (docs/web.md), over real HTTP on loopback: the
// endpoints, the event stream, a preview frame, and bad input (oversized headers and bodies,
// malformed JSON, a cross-origin POST, path traversal, a missing or wrong credential, slow
// clients), each refused with its status while the daemon keeps answering and processing frames.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <thread>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "tests/integration/daemon_harness.h"

using namespace diminish::test;
namespace fs = std::filesystem;
using nlohmann::json;
using namespace std::chrono_literals;

namespace {

const std::string kCube = DIMINISH_VISP_IMAGES_DIR "/cube";
const std::string kIntrinsics = DIMINISH_SOURCE_DIR "/config/demo/visp-cube-intrinsics.txt";

std::vector<std::string> webSettings(const TempDir& dir, const std::string& listen = "127.0.0.1:0",
                                     const std::string& token_file = "") {
  return {"store.state_dir=\"" + dir.path() + "/state\"", "daemon.socket=\"" + dir.path() + "/ctl.sock\"",
          "daemon.source=\"" + kCube + "\"", "daemon.intrinsics=\"" + kIntrinsics + "\"", "daemon.replay_mode=\"live\"",
          "web.listen=\"" + listen + "\"", "web.token_file=\"" + token_file + "\""};
}

int connectTo(int port) {
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_port = htons(uint16_t(port));
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&address), sizeof address) != 0) {
    ::close(fd);
    return -1;
  }
  return fd;
}

// Reads until the peer closes, `limit` bytes arrived, or `timeout` passes.
std::string readAll(int fd, std::chrono::milliseconds timeout, size_t limit = 64 << 20) {
  std::string data;
  const auto until = std::chrono::steady_clock::now() + timeout;
  char buffer[65536];
  while (data.size() < limit) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(until - std::chrono::steady_clock::now()).count();
    if (left <= 0) break;
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, int(left)) <= 0) break;
    const ssize_t n = ::read(fd, buffer, sizeof buffer);
    if (n <= 0) break;
    data.append(buffer, size_t(n));
  }
  return data;
}

struct HttpReply {
  int status = 0;
  std::string head, body;
};

// One request written as is (raw: the test decides every byte), the reply read to its end.
HttpReply rawHttp(int port, const std::string& request, std::chrono::milliseconds timeout = 30s) {
  HttpReply reply;
  const int fd = connectTo(port);
  if (fd < 0) return reply;
  size_t sent = 0;
  while (sent < request.size()) {
    const ssize_t n = ::send(fd, request.data() + sent, request.size() - sent, MSG_NOSIGNAL);
    if (n <= 0) break;
    sent += size_t(n);
  }
  const std::string data = readAll(fd, timeout);
  ::close(fd);
  const size_t end = data.find("\r\n\r\n");
  reply.head = data.substr(0, end);
  if (end != std::string::npos) reply.body = data.substr(end + 4);
  if (data.rfind("HTTP/1.", 0) == 0 && data.size() > 12) reply.status = std::atoi(data.c_str() + 9);
  return reply;
}

HttpReply get(int port, const std::string& path, const std::string& extra = "") {
  return rawHttp(port, "GET " + path + " HTTP/1.1\r\nHost: 127.0.0.1\r\n" + extra + "Connection: close\r\n\r\n");
}

HttpReply post(int port, const std::string& path, const std::string& body, const std::string& extra = "") {
  return rawHttp(port, "POST " + path + " HTTP/1.1\r\nHost: 127.0.0.1:" + std::to_string(port) +
                           "\r\nContent-Type: application/json\r\nContent-Length: " + std::to_string(body.size()) + "\r\n" +
                           extra + "Connection: close\r\n\r\n" + body);
}

// The chunked body of a reply, joined (libmicrohttpd answers HTTP/1.1 with chunks when the
// size is not known up front, as for JSON made on the fly... or sends Content-Length).
std::string dechunk(const HttpReply& reply) {
  if (reply.head.find("chunked") == std::string::npos) return reply.body;
  std::string out;
  size_t at = 0;
  while (at < reply.body.size()) {
    const size_t line_end = reply.body.find("\r\n", at);
    if (line_end == std::string::npos) break;
    const size_t size = std::stoul(reply.body.substr(at, line_end - at), nullptr, 16);
    if (size == 0) break;
    out += reply.body.substr(line_end + 2, size);
    at = line_end + 2 + size + 2;
  }
  return out;
}

int webPort(const std::string& socket, DaemonProcess& daemon, json* web = nullptr) {
  json status;
  if (!waitForStatus(socket, [](const json& s) { return s.contains("web") && (s["web"].contains("url") || s["web"].contains("error")); },
                     60s, &status)) {
    ADD_FAILURE() << "no web status: " << daemon.log();
    return -1;
  }
  if (web) *web = status["web"];
  if (!status["web"].contains("url")) return -1;
  const std::string url = status["web"]["url"];
  return std::atoi(url.c_str() + url.rfind(':') + 1);
}

}  // namespace

TEST(DaemonWeb, TheEndpointsAnswer) {
  if (!fs::is_directory(kCube)) GTEST_SKIP() << "no " << kCube;
  TempDir dir;
  const std::string socket = dir.path() + "/ctl.sock";
  DaemonProcess daemon(webSettings(dir), dir.path() + "/daemon.log");
  const int port = webPort(socket, daemon);
  ASSERT_GT(port, 0) << daemon.log();
  ASSERT_TRUE(waitForStatus(socket, [](const json& s) { return s["source"]["frame_rate"].get<double>() > 0; }, 60s));

  const HttpReply page = get(port, "/");
  EXPECT_EQ(page.status, 200);
  EXPECT_NE(dechunk(page).find("diminish setup"), std::string::npos);
  EXPECT_NE(page.head.find("Content-Security-Policy"), std::string::npos);

  const HttpReply health = get(port, "/healthz");
  EXPECT_EQ(health.status, 200) << health.body;
  EXPECT_TRUE(json::parse(dechunk(health))["ready"].get<bool>());

  const HttpReply metrics = get(port, "/metrics");
  EXPECT_EQ(metrics.status, 200);
  EXPECT_NE(metrics.head.find("text/plain; version=0.0.4"), std::string::npos);
  EXPECT_NE(dechunk(metrics).find("\ndiminish_frames_processed_total "), std::string::npos);
  EXPECT_NE(dechunk(metrics).find("diminish_state{state=\"idle\"} 1"), std::string::npos);

  const HttpReply status = get(port, "/api/status");
  ASSERT_EQ(status.status, 200);
  const json s = json::parse(dechunk(status));
  EXPECT_EQ(s["data"]["state"], "idle");
  EXPECT_GT(s["data"]["source"]["frame_rate"].get<double>(), 0.0);

  // A command through the same table as the socket: its checks and its errors.
  const HttpReply clear = post(port, "/api/command", R"({"cmd":"roi.clear"})");
  EXPECT_EQ(clear.status, 200) << clear.body;
  const HttpReply typed = post(port, "/api/command", R"({"cmd":"model.save","name":7})");
  EXPECT_EQ(typed.status, 422);
  EXPECT_EQ(json::parse(dechunk(typed))["error"], "model.save: 'name' must be a string");
  const HttpReply unknown = post(port, "/api/command", R"({"cmd":"self.destruct"})");
  EXPECT_EQ(json::parse(dechunk(unknown))["error"], "unknown command 'self.destruct'");

  // A preview frame of the live input: a JPEG of the camera's size.
  const HttpReply frame = get(port, "/api/preview.jpg?view=input");
  ASSERT_EQ(frame.status, 200) << frame.body.substr(0, 200);
  const std::string jpeg = dechunk(frame);
  const cv::Mat image = cv::imdecode(std::vector<unsigned char>(jpeg.begin(), jpeg.end()), cv::IMREAD_COLOR);
  ASSERT_FALSE(image.empty());
  const json calibration = s["data"]["source"]["calibration"];
  EXPECT_EQ(image.cols, calibration["width"].get<int>());
  EXPECT_EQ(image.rows, calibration["height"].get<int>());

  // The event stream: an ROI change from the socket shows up on it.
  const int events = connectTo(port);
  ASSERT_GE(events, 0);
  const std::string ask = "GET /api/events HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n";
  ASSERT_EQ(::send(events, ask.data(), ask.size(), MSG_NOSIGNAL), ssize_t(ask.size()));
  std::string stream = readAll(events, 2s);
  EXPECT_NE(stream.find("text/event-stream"), std::string::npos);
  ASSERT_EQ(ctl(socket, "roi clear").rc, 0);
  const auto until = std::chrono::steady_clock::now() + 20s;
  while (stream.find("\"type\":\"rois\"") == std::string::npos && std::chrono::steady_clock::now() < until)
    stream += readAll(events, 500ms);
  ::close(events);
  EXPECT_NE(stream.find("\"type\":\"rois\""), std::string::npos) << stream;

  const HttpReply log = get(port, "/api/log");
  EXPECT_NE(dechunk(log).find("setup page http://127.0.0.1:"), std::string::npos);
  EXPECT_EQ(daemon.terminate(), 0) << daemon.log();
}

TEST(DaemonWeb, BadHttpIsRefusedAndTheDaemonKeepsGoing) {
  if (!fs::is_directory(kCube)) GTEST_SKIP() << "no " << kCube;
  TempDir dir;
  const std::string socket = dir.path() + "/ctl.sock";
  DaemonProcess daemon(webSettings(dir), dir.path() + "/daemon.log");
  const int port = webPort(socket, daemon);
  ASSERT_GT(port, 0) << daemon.log();

  EXPECT_EQ(post(port, "/api/command", "{\"cmd\":").status, 400);
  EXPECT_EQ(post(port, "/api/command", "1e999").status, 400);
  EXPECT_EQ(post(port, "/api/command", R"({"cmd":"capture.start"})", "Origin: http://evil.example\r\n").status, 403);
  EXPECT_EQ(rawHttp(port, "POST /api/command HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: text/plain\r\nContent-Length: 22\r\n"
                          "Connection: close\r\n\r\n{\"cmd\":\"capture.start\"}")
                .status,
            403)
      << "a body a cross-site form could send";
  EXPECT_EQ(get(port, "/../../etc/passwd").status, 404);
  EXPECT_EQ(get(port, "/api/snapshots/..%2F..%2Fmodels%2Fx.t3dm").status, 400);
  EXPECT_EQ(rawHttp(port, "DELETE /api/status HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n").status, 405);
  // A body over the limit (64 KiB), announced and sent.
  const std::string big(200000, 'x');
  EXPECT_EQ(post(port, "/api/command", big).status, 413);
  // Headers over the limit.
  const HttpReply huge = get(port, "/api/status", "X-Filler: " + std::string(40000, 'a') + "\r\n");
  EXPECT_TRUE(huge.status == 431 || huge.status == 413 || huge.status == 400) << huge.status << " " << huge.head;
  // Not HTTP at all.
  EXPECT_NE(rawHttp(port, std::string("\x16\x03\x01\x02\x00\x01\x00\x01\xfc\x03\x03", 11), 5s).status, 200);

  // Many slow clients: each sends half a request line and waits. They are bounded in number
  // (web.max_connections) and in time (closed when idle), and nobody else waits for them.
  std::vector<int> slow;
  for (int i = 0; i < 40; ++i) {
    const int fd = connectTo(port);
    if (fd < 0) continue;
    ::send(fd, "GET /api/sta", 12, MSG_NOSIGNAL);
    slow.push_back(fd);
  }
  json before, after;
  ASSERT_TRUE(waitForStatus(socket, [](const json&) { return true; }, 30s, &before));
  std::this_thread::sleep_for(2s);
  ASSERT_TRUE(waitForStatus(socket, [](const json&) { return true; }, 30s, &after)) << "the socket stopped answering";
  EXPECT_GT(after["source"]["frames_processed"].get<int>(), before["source"]["frames_processed"].get<int>())
      << "frames stopped while slow clients held the page";
  // Within the idle timeout (15 s) and a margin, every slow connection is closed by the daemon.
  int closed = 0;
  for (int fd : slow) {
    readAll(fd, 40s, 1 << 20);  // returns at the daemon's close (or after 40 s)
    char c;
    if (::recv(fd, &c, 1, MSG_DONTWAIT) == 0) ++closed;
    ::close(fd);
  }
  EXPECT_EQ(closed, int(slow.size())) << "slow clients left open";
  // The page answers again once they are gone: within seconds, not necessarily at the first try.
  // libmicrohttpd frees a closed connection's slot on its own thread after the close the client
  // saw, so a request sent at once may still find the limits taken (CI, a loaded machine: no reply).
  int health = 0;
  for (const auto deadline = std::chrono::steady_clock::now() + 10s; std::chrono::steady_clock::now() < deadline;
       std::this_thread::sleep_for(200ms))
    if ((health = get(port, "/healthz").status) == 200) break;
  EXPECT_EQ(health, 200) << "the page does not answer again once they are gone";
  EXPECT_TRUE(daemon.running());
  EXPECT_EQ(daemon.terminate(), 0) << daemon.log();
}

TEST(DaemonWeb, ALanAddressNeedsACredentialOfMode0600) {
  if (!fs::is_directory(kCube)) GTEST_SKIP() << "no " << kCube;
  TempDir dir;
  const std::string socket = dir.path() + "/ctl.sock";
  {
    DaemonProcess daemon(webSettings(dir, "0.0.0.0:0"), dir.path() + "/daemon-lan.log");
    json web;
    EXPECT_EQ(webPort(socket, daemon, &web), -1);
    EXPECT_NE(web.value("error", "").find("web.token_file"), std::string::npos) << web.dump();
    EXPECT_EQ(ctl(socket, "status").rc, 0) << "the daemon runs on without its page";
    EXPECT_EQ(daemon.terminate(), 0);
  }
  const std::string token_file = dir.path() + "/web-token";
  std::ofstream(token_file) << "a-credential-of-some-length\n";
  ::chmod(token_file.c_str(), 0644);
  {
    DaemonProcess daemon(webSettings(dir, "127.0.0.1:0", token_file), dir.path() + "/daemon-0644.log");
    json web;
    EXPECT_EQ(webPort(socket, daemon, &web), -1);
    EXPECT_NE(web.value("error", "").find("chmod 600"), std::string::npos) << web.dump();
    EXPECT_EQ(daemon.terminate(), 0);
  }
  ::chmod(token_file.c_str(), 0600);
  {
    DaemonProcess daemon(webSettings(dir, "127.0.0.1:0", token_file), dir.path() + "/daemon-0600.log");
    const int port = webPort(socket, daemon);
    ASSERT_GT(port, 0) << daemon.log();
    EXPECT_EQ(get(port, "/").status, 200) << "the page loads, to show its login";
    EXPECT_EQ(get(port, "/api/status").status, 401);
    EXPECT_EQ(post(port, "/api/command", R"({"cmd":"roi.clear"})").status, 401);
    EXPECT_EQ(get(port, "/api/status", "Authorization: Bearer wrong-credential-here\r\n").status, 401);
    EXPECT_EQ(get(port, "/api/status", "Authorization: Bearer a-credential-of-some-length\r\n").status, 200);
    const HttpReply login = post(port, "/api/login", R"({"token":"a-credential-of-some-length"})");
    ASSERT_EQ(login.status, 200);
    const size_t at = login.head.find("diminish_session=");
    ASSERT_NE(at, std::string::npos) << login.head;
    const std::string cookie = login.head.substr(at, login.head.find(';', at) - at);
    EXPECT_EQ(post(port, "/api/command", R"({"cmd":"roi.clear"})", "Cookie: " + cookie + "\r\n").status, 200);
    EXPECT_EQ(daemon.terminate(), 0);
  }
}
