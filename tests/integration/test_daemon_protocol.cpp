// The control socket under bad input, sd_notify, missing cameras and the configuration: each bad
// request gets its error (or its connection is dropped), the daemon stays up, other clients go on.
#include <cstring>
#include <filesystem>
#include <fstream>
#include <set>
#include <thread>

#include <gtest/gtest.h>

#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include "tests/integration/daemon_harness.h"

namespace diminish::test {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using namespace std::chrono_literals;

const std::string kCube = DIMINISH_VISP_IMAGES_DIR "/cube";
const std::string kIntrinsics = DIMINISH_SOURCE_DIR "/config/demo/visp-cube-intrinsics.txt";

std::vector<std::string> liveSettings(const TempDir& dir, const std::string& source, int max_clients = 16) {
  return {"store.state_dir=\"" + dir.path() + "/state\"", "daemon.socket=\"" + dir.path() + "/ctl.sock\"",
          "daemon.source=\"" + source + "\"", "daemon.intrinsics=\"" + kIntrinsics + "\"", "daemon.replay_mode=\"live\"",
          "daemon.max_clients=" + std::to_string(max_clients)};
}

bool socketReady(const std::string& socket) {
  return waitForStatus(socket, [](const json&) { return true; }, std::chrono::seconds(60));
}

// One reply, skipping events.
std::optional<json> replyTo(RawClient& client, const json& id) {
  while (auto message = client.readJson()) {
    if (message->contains("id") && (*message)["id"] == id) return message;
  }
  return std::nullopt;
}

TEST(DaemonProtocol, BadRequestsGetErrorsAndNeverHurtOtherClients) {
  if (!fs::is_directory(kCube)) GTEST_SKIP() << "no " << kCube;
  TempDir dir;
  const std::string socket = dir.path() + "/ctl.sock";
  DaemonProcess daemon(liveSettings(dir, kCube, 8), dir.path() + "/daemon.log");
  ASSERT_TRUE(socketReady(socket)) << daemon.log();

  RawClient bystander(socket);
  const auto version = bystander.readJson();
  ASSERT_TRUE(version.has_value());
  EXPECT_EQ((*version)["type"], "version");
  EXPECT_EQ((*version)["protocol"], 1);
  ASSERT_TRUE(bystander.sendRaw(R"({"id":"s","cmd":"subscribe"})" "\n"));
  ASSERT_TRUE(replyTo(bystander, "s").has_value());

  RawClient bad(socket);
  ASSERT_TRUE(bad.readJson().has_value());
  const auto expectError = [&](const std::string& line, const json& id, const std::string& contains) {
    ASSERT_TRUE(bad.sendRaw(line + "\n"));
    const auto reply = replyTo(bad, id);
    ASSERT_TRUE(reply.has_value()) << line;
    EXPECT_FALSE((*reply)["ok"].get<bool>()) << line;
    EXPECT_NE((*reply)["error"].get<std::string>().find(contains), std::string::npos) << line << " -> " << reply->dump();
  };
  expectError("this is not json", nullptr, "malformed JSON");
  expectError("{\"id\":1,\"cmd\":", nullptr, "malformed JSON");
  expectError("[1,2,3]", nullptr, "'cmd'");
  expectError(R"({"id":2})", 2, "'cmd'");
  expectError(R"({"id":3,"cmd":42})", 3, "'cmd'");
  expectError(R"({"id":{"a":1},"cmd":"status"})", nullptr, "'id'");
  expectError(R"({"id":4,"cmd":"no.such.command"})", 4, "unknown command");
  expectError(R"({"id":5,"cmd":"model.save","name":5})", 5, "must be a string");
  expectError(R"({"id":6,"cmd":"model.save"})", 6, "required");
  expectError(R"({"id":7,"cmd":"model.load","name":"models/../../etc/passwd"})", 7, "no paths");
  expectError(R"({"id":8,"cmd":"snapshot","name":".hidden"})", 8, "start with");
  expectError(R"({"id":9,"cmd":"roi.place","x":"left","y":1})", 9, "must be a number");
  expectError(R"({"id":10,"cmd":"roi.set","rois":[{"base":[0,0]}]})", 10, "no model");
  expectError(R"({"id":11,"cmd":"diminish.on"})", 11, "no model");
  expectError(R"({"id":12,"cmd":"capture.stop"})", 12, "not capturing");
  expectError(R"({"id":13,"cmd":"config.get","key":"daemon.nothing"})", 13, "unknown option");
  expectError(R"({"id":21,"cmd":"roi.region"})", 21, "give 'polygon' or 'ellipse'");
  expectError(R"({"id":22,"cmd":"roi.region","polygon":"square"})", 22, "'polygon'");
  expectError(R"({"id":23,"cmd":"roi.region","polygon":[[1,2],[3,"4"],[5,6]]})", 23, "[x, y]");
  expectError(R"({"id":24,"cmd":"roi.region","ellipse":{"centre":[100,100]}})", 24, "'radii'");
  expectError(R"({"id":25,"cmd":"roi.region","ellipse":{"centre":[100,100],"radii":[-5,9]}})", 25, "finite and positive");
  expectError(R"({"id":26,"cmd":"roi.region","polygon":[[1,2],[30,4],[5,60]]})", 26, "no model");
  expectError(R"({"id":27,"cmd":"roi.region","polygon":[[1,2],[1e300,4],[5,60]]})", 27, "within 1e6");
  expectError(R"({"id":29,"cmd":"roi.place","x":1e300,"y":1})", 29, "within 1e6");
  expectError(R"({"id":28,"cmd":"roi.region","ellipse":{"centre":[100,100],"radii":[1e300,9]}})", 28, "within 1e6");
  // The same connection still works after all that.
  ASSERT_TRUE(bad.sendRaw(R"({"id":14,"cmd":"config.get","key":"daemon.max_clients"})" "\n"));
  const auto value = replyTo(bad, 14);
  ASSERT_TRUE(value.has_value());
  EXPECT_TRUE((*value)["ok"].get<bool>()) << value->dump();
  EXPECT_EQ((*value)["data"]["value"], "8");

  // A 1 MiB line: an error, then the connection is dropped.
  {
    RawClient huge(socket);
    ASSERT_TRUE(huge.readJson().has_value());
    std::string line = R"({"id":1,"cmd":"status","pad":")" + std::string(1 << 20, 'x') + "\"}\n";
    huge.sendRaw(line);  // may fail part-way once the daemon has closed: that is the point
    const auto reply = huge.readJson();
    ASSERT_TRUE(reply.has_value());
    EXPECT_FALSE((*reply)["ok"].get<bool>());
    EXPECT_NE((*reply)["error"].get<std::string>().find("longer than"), std::string::npos) << reply->dump();
    EXPECT_TRUE(huge.closedByPeer());
  }
  // Clients that go away mid-request: half a line, and a request whose reply nobody reads.
  {
    RawClient half(socket);
    half.sendRaw(R"({"id":1,"cmd":"sta)");
    half.close();
    RawClient gone(socket);
    gone.sendRaw(R"({"id":1,"cmd":"snapshot","name":"orphan"})" "\n" R"({"id":2,"cmd":"status"})" "\n");
    gone.close();
  }
  // Too many connections: the one over the limit is told so and closed; the others are served.
  {
    // Until the daemon has seen the closed ones: by its own count, not after a fixed sleep (a
    // slow daemon, under ThreadSanitizer, took longer than the 300 ms this once waited).
    for (int attempt = 0;; ++attempt) {
      const json id = "count-" + std::to_string(attempt);
      ASSERT_TRUE(bystander.sendRaw(json{{"id", id}, {"cmd", "status"}}.dump() + "\n"));
      const auto counted = replyTo(bystander, id);
      ASSERT_TRUE(counted.has_value());
      if ((*counted)["data"]["clients"] == 2) break;  // bystander and bad
      ASSERT_LT(attempt, 1200) << "the closed connections are still counted: " << counted->dump();
      std::this_thread::sleep_for(50ms);
    }
    std::vector<std::unique_ptr<RawClient>> extra;
    // bystander and bad are connected: 6 more reach the limit of 8.
    for (int i = 0; i < 6; ++i) {
      extra.push_back(std::make_unique<RawClient>(socket));
      const auto hello = extra.back()->readJson();
      ASSERT_TRUE(hello.has_value());
      EXPECT_EQ((*hello)["type"], "version") << i;
    }
    RawClient over(socket);
    const auto refusal = over.readJson();
    ASSERT_TRUE(refusal.has_value());
    EXPECT_EQ((*refusal)["type"], "error");
    EXPECT_TRUE(over.closedByPeer());
  }

  // The daemon is up and the bystander is served as before.
  EXPECT_TRUE(daemon.running());
  ASSERT_TRUE(bystander.sendRaw(R"({"id":"after","cmd":"status"})" "\n"));
  const auto status = replyTo(bystander, "after");
  ASSERT_TRUE(status.has_value());
  EXPECT_TRUE((*status)["ok"].get<bool>());
  EXPECT_EQ((*status)["data"]["state"], "idle");
  // The replay opens on the engine's own thread, in its own time (later under ThreadSanitizer
  // than the requests above take): wait for it rather than expect it by now.
  EXPECT_TRUE(waitForStatus(socket, [](const json& s) { return s["source"]["open"] == true; }, std::chrono::seconds(60)))
      << daemon.log();
  const CtlResult ctl_status = ctl(socket, "status");
  EXPECT_EQ(ctl_status.rc, 0) << ctl_status.output;
  // diminishctl reports a refusal with the daemon's text and a non-zero exit.
  const CtlResult refused = ctl(socket, "diminish on");
  EXPECT_EQ(refused.rc, 1);
  EXPECT_NE(refused.output.find("no model"), std::string::npos) << refused.output;
  // The log names each client's peer credentials.
  EXPECT_NE(daemon.log().find("uid " + std::to_string(getuid())), std::string::npos);
  EXPECT_EQ(daemon.terminate(), 0) << daemon.log();
  EXPECT_FALSE(fs::exists(socket)) << "the socket is removed at exit";
}

TEST(DaemonProtocol, NotifiesSystemd) {
  if (!fs::is_directory(kCube)) GTEST_SKIP() << "no " << kCube;
  TempDir dir;
  const std::string notify_path = dir.path() + "/notify.sock";
  const int listener = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  ASSERT_GE(listener, 0);
  sockaddr_un address{};
  address.sun_family = AF_UNIX;
  std::strncpy(address.sun_path, notify_path.c_str(), sizeof address.sun_path - 1);
  ASSERT_EQ(::bind(listener, reinterpret_cast<const sockaddr*>(&address), sizeof address), 0);
  timeval timeout{1, 0};
  setsockopt(listener, SOL_SOCKET, SO_RCVTIMEO, &timeout, sizeof timeout);

  const std::string socket = dir.path() + "/ctl.sock";
  DaemonProcess daemon(liveSettings(dir, kCube), dir.path() + "/daemon.log",
                       {"NOTIFY_SOCKET=" + notify_path, "WATCHDOG_USEC=400000"});
  std::vector<std::string> messages;
  bool socket_bound_at_ready = false;
  const auto receive = [&](std::chrono::seconds within, const std::string& wanted) {
    const auto deadline = std::chrono::steady_clock::now() + within;
    while (std::chrono::steady_clock::now() < deadline) {
      char buffer[4096];
      const ssize_t n = ::recv(listener, buffer, sizeof buffer, 0);
      if (n <= 0) continue;
      const std::string message(buffer, size_t(n));
      if (message == "READY=1") socket_bound_at_ready = fs::exists(socket);
      messages.push_back(message);
      if (message.rfind(wanted, 0) == 0) return true;
    }
    return false;
  };
  ASSERT_TRUE(receive(60s, "READY=1")) << daemon.log();
  EXPECT_TRUE(socket_bound_at_ready);
  ASSERT_TRUE(receive(10s, "STATUS=")) << daemon.log();
  EXPECT_NE(messages.back().find("idle"), std::string::npos) << messages.back();
  ASSERT_TRUE(receive(10s, "WATCHDOG=1")) << daemon.log();
  kill(daemon.pid(), SIGTERM);
  EXPECT_TRUE(receive(30s, "STOPPING=1"));
  EXPECT_EQ(daemon.wait(std::chrono::seconds(30)), 0) << daemon.log();
  ::close(listener);
}

TEST(DaemonProtocol, MissingCameraIsReportedAndTheDaemonStaysUp) {
  TempDir dir;
  const std::string socket = dir.path() + "/ctl.sock";
  DaemonProcess daemon(liveSettings(dir, dir.path() + "/no-such-camera"), dir.path() + "/daemon.log");
  json status;
  ASSERT_TRUE(waitForStatus(socket, [](const json& s) {
    for (const auto& d : s["degraded"]) if (d == "no-camera") return true;
    return false;
  }, std::chrono::seconds(60), &status)) << status.dump() << daemon.log();
  EXPECT_EQ(status["state"], "idle");
  EXPECT_FALSE(status["source"]["open"].get<bool>());
  const CtlResult capture = ctl(socket, "capture start");
  EXPECT_EQ(capture.rc, 1);
  EXPECT_NE(capture.output.find("no camera"), std::string::npos) << capture.output;
  EXPECT_EQ(ctl(dir.path() + "/nobody.sock", "status").rc, 3) << "no daemon there";
  EXPECT_EQ(daemon.terminate(), 0) << daemon.log();
}

// The cube has no calibration board: the calibration runs, finds nothing, and says so.
TEST(DaemonProtocol, CalibrateRunsAndReportsWhatItLacks) {
  if (!fs::is_directory(kCube)) GTEST_SKIP() << "no " << kCube;
  TempDir dir;
  const std::string socket = dir.path() + "/ctl.sock";
  DaemonProcess daemon(liveSettings(dir, kCube), dir.path() + "/daemon.log");
  ASSERT_TRUE(waitForStatus(socket, [](const json& s) { return s["source"]["open"] == true; }, std::chrono::seconds(60)))
      << daemon.log();
  const CtlResult bad = ctl(socket, "calibrate start --pattern hexagons:9x6:25");
  EXPECT_EQ(bad.rc, 1);
  EXPECT_NE(bad.output.find("KIND:COLUMNSxROWS:SPACING_MM"), std::string::npos) << bad.output;
  const CtlResult start = ctl(socket, "calibrate start --pattern chessboard:9x6:25");
  ASSERT_EQ(start.rc, 0) << start.output << daemon.log();
  EXPECT_EQ(ctl(socket, "status").data["state"], "calibrating");
  json status;
  ASSERT_TRUE(waitForStatus(socket, [](const json& s) { return s.contains("calibration") && s["calibration"]["frames"].get<int>() > 3; },
                            std::chrono::seconds(60), &status))
      << status.dump() << daemon.log();
  EXPECT_EQ(status["calibration"]["found"], 0);
  const CtlResult capture = ctl(socket, "capture start");
  EXPECT_EQ(capture.rc, 1);
  EXPECT_NE(capture.output.find("calibrating"), std::string::npos) << capture.output;
  const CtlResult stop = ctl(socket, "calibrate stop");
  EXPECT_EQ(stop.rc, 1);
  EXPECT_NE(stop.output.find("calibration:"), std::string::npos) << stop.output;
  EXPECT_EQ(ctl(socket, "status").data["state"], "idle");
  EXPECT_FALSE(fs::exists(dir.path() + "/state/calibration.txt"));
  EXPECT_EQ(daemon.terminate(), 0) << daemon.log();
}

// The default two-button mapping, pressed through the socket: A short starts the capture, A long
// discards it, B short cannot diminish without a model (the daemon says so in its log).
TEST(DaemonProtocol, ButtonsRunTheirConfiguredActions) {
  if (!fs::is_directory(kCube)) GTEST_SKIP() << "no " << kCube;
  TempDir dir;
  const std::string socket = dir.path() + "/ctl.sock";
  DaemonProcess daemon(liveSettings(dir, kCube), dir.path() + "/daemon.log");
  ASSERT_TRUE(waitForStatus(socket, [](const json& s) { return s["source"]["open"] == true; }, std::chrono::seconds(60)))
      << daemon.log();
  CtlResult press = ctl(socket, "button a short");
  ASSERT_EQ(press.rc, 0) << press.output;
  EXPECT_EQ(press.data["action"], "capture-toggle");
  EXPECT_TRUE(waitForStatus(socket, [](const json& s) { return s["state"] == "capturing"; }, std::chrono::seconds(20)));
  press = ctl(socket, "button a long");
  EXPECT_EQ(press.data["action"], "capture-cancel");
  EXPECT_TRUE(waitForStatus(socket, [](const json& s) { return s["state"] == "idle"; }, std::chrono::seconds(20)));
  press = ctl(socket, "button b short");
  EXPECT_EQ(press.data["action"], "diminish-toggle");
  EXPECT_EQ(ctl(socket, "button c").rc, 1);
  EXPECT_EQ(daemon.terminate(), 0) << daemon.log();
  EXPECT_NE(daemon.log().find("button: diminish-toggle: no model"), std::string::npos) << daemon.log();
}

// Peer credentials decide: with the socket opened to everyone (an administrator's choice), a user
// who is neither root, the daemon's user nor in its group may read status but change nothing.
TEST(DaemonProtocol, OnlyPrivilegedPeersChangeState) {
  if (!fs::is_directory(kCube)) GTEST_SKIP() << "no " << kCube;
  if (getuid() != 0 || !fs::exists("/usr/bin/setpriv")) GTEST_SKIP() << "needs root and setpriv to act as another user";
  TempDir dir;
  fs::permissions(dir.path(), fs::perms::all);  // nobody must reach the socket inside
  const std::string socket = dir.path() + "/ctl.sock";
  DaemonProcess daemon(liveSettings(dir, kCube), dir.path() + "/daemon.log");
  ASSERT_TRUE(socketReady(socket)) << daemon.log();
  EXPECT_EQ(fs::status(socket).permissions() & fs::perms::all,
            fs::perms::owner_read | fs::perms::owner_write | fs::perms::group_read | fs::perms::group_write);
  fs::permissions(socket, fs::perms::all);
  const std::string as_nobody = "/usr/bin/setpriv --reuid=65534 --regid=65534 --clear-groups " DIMINISH_BIN_DIR "/diminishctl --socket " +
                                shellQuote(socket) + " ";
  std::string output;
  EXPECT_EQ(shell(as_nobody + "status", output), 0) << output;
  output.clear();
  EXPECT_EQ(shell(as_nobody + "capture start", output), 1) << output;
  EXPECT_NE(output.find("permission denied"), std::string::npos) << output;
  EXPECT_EQ(ctl(socket, "status").data["state"], "idle");
  EXPECT_EQ(daemon.terminate(), 0) << daemon.log();
  EXPECT_NE(daemon.log().find("uid 65534 gid 65534 (read only)"), std::string::npos) << daemon.log();
}

TEST(DaemonConfig, PrintsAndValidatesTheConfiguration) {
  const std::string bin = DIMINISH_BIN_DIR "/diminishd";
  std::string text;
  EXPECT_EQ(shell(bin + " --print-config --set daemon.socket='\"/tmp/x.sock\"' --set daemon.max_pending=3", text), 0) << text;
  EXPECT_NE(text.find("[daemon]"), std::string::npos);
  EXPECT_NE(text.find("socket = \"/tmp/x.sock\""), std::string::npos) << text;
  EXPECT_NE(text.find("max_pending = 3"), std::string::npos);
  TempDir dir;
  const std::string file = dir.path() + "/bad.toml";
  std::ofstream(file) << "[daemon]\nmax_clients = 0\nreplay_mode = \"sometimes\"\n";
  text.clear();
  EXPECT_EQ(shell(bin + " --config " + file, text), 2) << text;
  EXPECT_NE(text.find(file + ":2:"), std::string::npos) << text;
  EXPECT_NE(text.find(file + ":3:"), std::string::npos) << text;
}

}  // namespace
}  // namespace diminish::test
