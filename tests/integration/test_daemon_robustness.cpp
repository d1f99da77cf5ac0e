// Regression tests for what probing diminishd with bad input found (issue 13): a number outside
// double range, ROIs pushed to infinity, a state directory that cannot be made, over-long lines
// followed by more requests, orphan journals, huge list indices, one unreadable recorded frame,
// settings only checked at run time, an image-folder output without a size limit, and the
// docs/daemon.md recipe run as written. Each drives the daemon only through its socket or
// diminishctl.
#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <thread>

#include <gtest/gtest.h>

#include "tests/integration/daemon_harness.h"

namespace diminish::test {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using namespace std::chrono_literals;

const std::string kCube = DIMINISH_VISP_IMAGES_DIR "/cube";
const std::string kIntrinsics = DIMINISH_SOURCE_DIR "/config/demo/visp-cube-intrinsics.txt";

std::vector<std::string> settingsFor(const TempDir& dir, const std::string& source, const std::string& mode = "live") {
  return {"store.state_dir=\"" + dir.path() + "/state\"", "daemon.socket=\"" + dir.path() + "/ctl.sock\"",
          "daemon.source=\"" + source + "\"", "daemon.intrinsics=\"" + kIntrinsics + "\"",
          "daemon.replay_mode=\"" + mode + "\""};
}

// A small model of the cube scene (the first 30 frames) made by the offline tool, stored as
// state/models/cube.t3dm: the ROI tests need a model, not a capture.
void makeCubeModel(const TempDir& dir) {
  fs::create_directories(dir.path() + "/state/models");
  std::string output;
  const std::string command = std::string(DIMINISH_BIN_DIR "/diminish capture ") + shellQuote(kCube) + " --intrinsics " +
                              shellQuote(kIntrinsics) + " --end 30 -q -o " + shellQuote(dir.path() + "/state/models/cube.t3dm");
  ASSERT_EQ(shell(command, output), 0) << output;
}

std::optional<json> replyTo(RawClient& client, const json& id) {
  while (auto message = client.readJson()) {
    if (message->contains("id") && (*message)["id"] == id) return message;
  }
  return std::nullopt;
}

size_t count(const std::string& text, const std::string& what) {
  size_t n = 0;
  for (size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + what.size())) ++n;
  return n;
}

// (1) A number the JSON parser cannot hold is that request's error, from any peer.
TEST(DaemonRobustness, ANumberOutOfDoubleRangeIsAnErrorNotAnExit) {
  if (!fs::is_directory(kCube)) GTEST_SKIP() << "no " << kCube;
  TempDir dir;
  const std::string socket = dir.path() + "/ctl.sock";
  DaemonProcess daemon(settingsFor(dir, kCube), dir.path() + "/daemon.log");
  ASSERT_TRUE(waitForStatus(socket, [](const json&) { return true; }, 60s)) << daemon.log();
  RawClient client(socket);
  ASSERT_TRUE(client.readJson().has_value());
  ASSERT_TRUE(client.sendRaw(R"({"id":1,"cmd":"status","x":1e999})" "\n" R"({"id":2,"cmd":"roi.place","x":-1e999,"y":1})" "\n"
                             R"({"id":3,"cmd":"status"})" "\n"));
  for (int i = 0; i < 2; ++i) {
    const auto reply = client.readJson();
    ASSERT_TRUE(reply.has_value()) << daemon.log();
    EXPECT_FALSE((*reply)["ok"].get<bool>());
    EXPECT_NE((*reply)["error"].get<std::string>().find("malformed JSON"), std::string::npos) << reply->dump();
  }
  const auto status = replyTo(client, 3);
  ASSERT_TRUE(status.has_value()) << daemon.log();
  EXPECT_TRUE((*status)["ok"].get<bool>());
  EXPECT_TRUE(daemon.running());
  EXPECT_EQ(daemon.terminate(), 0) << daemon.log();
}

// (2, 6) Every ROI change is checked before it is applied, while diminishing; a bad field of the
// state file loses only that field.
TEST(DaemonRobustness, RoisPushedToInfinityAreRefusedAndABadStateFileKeepsTheModel) {
  if (!fs::is_directory(kCube)) GTEST_SKIP() << "no " << kCube;
  TempDir dir;
  makeCubeModel(dir);
  const std::string socket = dir.path() + "/ctl.sock";
  {
    DaemonProcess daemon(settingsFor(dir, kCube), dir.path() + "/daemon-1.log");
    ASSERT_TRUE(waitForStatus(socket, [](const json& s) { return s["source"]["open"] == true; }, 60s)) << daemon.log();
    CtlResult r = ctl(socket, "model load cube");
    ASSERT_EQ(r.rc, 0) << r.output << daemon.log();
    // No axis: the model's up axis (estimated when a model has none stored).
    r = ctl(socket, "roi set --base 0,0,1 --radius 0.05 --height 0.1");
    ASSERT_EQ(r.rc, 0) << r.output;
    ASSERT_EQ(ctl(socket, "diminish on").rc, 0);
    const json before = ctl(socket, "status").data["rois"][0];
    for (int i = 0; i < 2; ++i) {
      r = ctl(socket, "roi adjust --radius-delta 1e308");
      EXPECT_EQ(r.rc, 1) << r.output;
      EXPECT_NE(r.output.find("radius"), std::string::npos) << r.output;
    }
    for (const char* bad : {"--move 1e308,0,0", "--height-delta 1e308", "--move 0,0,1e300"}) {
      r = ctl(socket, std::string("roi adjust ") + bad);
      EXPECT_EQ(r.rc, 1) << bad << ": " << r.output;
    }
    r = ctl(socket, "roi set --base 0,0,1 --radius 1e297 --height 0.1");
    EXPECT_EQ(r.rc, 1) << r.output;
    EXPECT_NE(r.output.find("far larger than the model"), std::string::npos) << r.output;
    r = ctl(socket, "send " + shellQuote(R"({"cmd":"roi.adjust","index":18446744073709551615})"));
    EXPECT_EQ(r.rc, 1);
    EXPECT_NE(r.output.find("no ROI 18446744073709551615 (there are 1)"), std::string::npos) << r.output;
    r = ctl(socket, "send " + shellQuote(R"({"cmd":"roi.adjust","index":-1})"));
    EXPECT_NE(r.output.find("no ROI -1"), std::string::npos) << r.output;
    r = ctl(socket, "send " + shellQuote(R"({"cmd":"roi.adjust","index":0.5})"));
    EXPECT_NE(r.output.find("must be an integer"), std::string::npos) << r.output;
    const json status = ctl(socket, "status").data;
    EXPECT_EQ(status["state"], "diminishing");
    EXPECT_EQ(status["rois"][0], before) << "a refused change changes nothing";
    EXPECT_TRUE(daemon.running());
    EXPECT_EQ(daemon.terminate(), 0) << daemon.log();
  }
  // A state file with one ROI that fails validation (as the old daemon wrote it) and one good one.
  {
    std::ofstream(dir.path() + "/state/daemon-state.json")
        << R"({"model": "cube", "rois": [{"base": [0, 0, 1], "axis": [0, 0, -1], "radius": null, "height": 0.1},)"
        << R"( {"base": [0, 0, 1], "axis": [0, 0, -1], "radius": 0.05, "height": 0.1}]})";
    DaemonProcess daemon(settingsFor(dir, kCube), dir.path() + "/daemon-2.log");
    json status;
    ASSERT_TRUE(waitForStatus(socket, [](const json& s) { return s["state"] == "ready"; }, 60s, &status))
        << status.dump() << daemon.log();
    EXPECT_EQ(status["model"]["name"], "cube");
    EXPECT_EQ(status["rois"].size(), 1u) << status.dump();
    EXPECT_EQ(daemon.terminate(), 0) << daemon.log();
    EXPECT_NE(daemon.log().find("ROI 0 left out"), std::string::npos) << daemon.log();
  }
}

// (3) A state directory that cannot be made is a storage error; the daemon stays up.
TEST(DaemonRobustness, AStateDirectoryThroughAFileIsAStorageErrorNotASegfault) {
  if (!fs::is_directory(kCube)) GTEST_SKIP() << "no " << kCube;
  TempDir dir;
  std::ofstream(dir.path() + "/a-file") << "not a directory\n";
  std::vector<std::string> settings = settingsFor(dir, kCube);
  settings[0] = "store.state_dir=\"" + dir.path() + "/a-file/state\"";
  const std::string socket = dir.path() + "/ctl.sock";
  DaemonProcess daemon(settings, dir.path() + "/daemon.log");
  json status;
  ASSERT_TRUE(waitForStatus(socket, [](const json&) { return true; }, 60s, &status)) << daemon.log();
  ASSERT_EQ(status["degraded"].size(), 1u) << status.dump();
  EXPECT_EQ(status["degraded"][0], "storage-error");
  EXPECT_NE(status["reasons"]["storage-error"].get<std::string>().find("Not a directory"), std::string::npos) << status.dump();
  EXPECT_EQ(ctl(socket, "model list").rc, 0);
  EXPECT_EQ(daemon.terminate(), 0) << daemon.log();
}

// (4) A complete line over the limit, with a request behind it in the same write: the error, then
// the connection closes (the request behind it is not taken).
TEST(DaemonRobustness, AnOverLongLineIsAnsweredAndClosesEvenWithARequestBehindIt) {
  if (!fs::is_directory(kCube)) GTEST_SKIP() << "no " << kCube;
  TempDir dir;
  const std::string socket = dir.path() + "/ctl.sock";
  DaemonProcess daemon(settingsFor(dir, kCube), dir.path() + "/daemon.log");
  ASSERT_TRUE(waitForStatus(socket, [](const json&) { return true; }, 60s)) << daemon.log();
  for (const size_t length : {size_t(65537), size_t(100000), size_t(131071)}) {
    RawClient client(socket);
    ASSERT_TRUE(client.readJson().has_value());
    const std::string line = R"({"id":1,"cmd":"status","pad":")" + std::string(length, 'x') + "\"}\n" + R"({"id":2,"cmd":"status"})" "\n";
    client.sendRaw(line);
    const auto reply = client.readJson();
    ASSERT_TRUE(reply.has_value()) << length;
    EXPECT_FALSE((*reply)["ok"].get<bool>());
    EXPECT_NE((*reply)["error"].get<std::string>().find("longer than 65536 bytes"), std::string::npos) << reply->dump();
    EXPECT_TRUE(client.closedByPeer()) << length;
  }
  EXPECT_EQ(ctl(socket, "status").rc, 0);
  EXPECT_EQ(daemon.terminate(), 0) << daemon.log();
}

// (5) What interrupted saves leave (partial models, their journals, partial snapshots) is removed at
// start; models and their own journals are not touched.
TEST(DaemonRobustness, OrphanJournalsAndPartialSnapshotsAreRemovedAtStart) {
  if (!fs::is_directory(kCube)) GTEST_SKIP() << "no " << kCube;
  TempDir dir;
  makeCubeModel(dir);
  const std::string state = dir.path() + "/state";
  fs::create_directories(state + "/snapshots");
  for (const char* orphan : {"/models/a.t3dm.partial", "/models/a.t3dm.partial-journal", "/models/b.t3dm.partial-journal",
                                    "/snapshots/s-input.png.partial.png", "/daemon-state.json.partial"})
    std::ofstream(state + orphan) << "left by a SIGKILL";
  std::ofstream(state + "/snapshots/kept-input.png") << "a snapshot";
  const std::string socket = dir.path() + "/ctl.sock";
  DaemonProcess daemon(settingsFor(dir, kCube), dir.path() + "/daemon.log");
  ASSERT_TRUE(waitForStatus(socket, [](const json&) { return true; }, 60s)) << daemon.log();
  std::vector<std::string> left;
  for (const auto& entry : fs::recursive_directory_iterator(state))
    if (entry.is_regular_file()) left.push_back(fs::relative(entry.path(), state).string());
  std::sort(left.begin(), left.end());
  EXPECT_EQ(left, (std::vector<std::string>{"models/cube.t3dm", "snapshots/kept-input.png"}));
  EXPECT_NE(daemon.log().find("removed 5 partial file(s)"), std::string::npos) << daemon.log();
  EXPECT_EQ(ctl(socket, "model load cube").rc, 0);
  EXPECT_EQ(daemon.terminate(), 0) << daemon.log();
}

// (7) One unreadable frame in a looping replay: skipped, counted, told once; the camera never
// flaps to no-camera and the replay goes on past it.
TEST(DaemonRobustness, AnUnreadableRecordedFrameIsSkippedCountedAndToldOnce) {
  if (!fs::is_directory(kCube)) GTEST_SKIP() << "no " << kCube;
  TempDir dir;
  const std::string frames = dir.path() + "/frames";
  fs::create_directories(frames);
  for (int i = 0; i < 6; ++i) {
    char name[32];
    std::snprintf(name, sizeof name, "/image.%04d.pgm", i);
    if (i == 3) std::ofstream(frames + name) << "P5 this is not an image";
    else fs::copy_file(kCube + name, frames + name);
  }
  const std::string socket = dir.path() + "/ctl.sock";
  DaemonProcess daemon(settingsFor(dir, frames), dir.path() + "/daemon.log");
  json status;
  bool ever_missing = false;
  // Several passes over the six frames (30 fps): the bad one is met each pass.
  ASSERT_TRUE(waitForStatus(socket, [&](const json& s) {
    for (const auto& d : s["degraded"]) ever_missing |= d == "no-camera";
    return s["source"]["frames_skipped"].get<int>() >= 3;
  }, 60s, &status)) << status.dump() << daemon.log();
  EXPECT_FALSE(ever_missing) << daemon.log();
  EXPECT_TRUE(status["source"]["open"].get<bool>());
  EXPECT_GE(status["source"]["frames_read"].get<int>(), 13) << "the replay goes on past the bad frame";
  EXPECT_EQ(daemon.terminate(), 0) << daemon.log();
  const std::string log = daemon.log();
  EXPECT_EQ(count(log, "frame 3 skipped"), 1u) << log;
  EXPECT_EQ(count(log, "no-camera"), 0u) << log;
}

// (8) Options that other layers parse are checked when the configuration loads, with file:line.
TEST(DaemonRobustness, OutputPatternAndRangeAreCheckedWhenTheConfigurationLoads) {
  TempDir dir;
  const std::string file = dir.path() + "/bad.toml";
  std::ofstream(file) << "[daemon]\noutput = \"ftp://x\"\ncalibration_pattern = \"hexagon\"\nreplay_range = \"5:2\"\n";
  std::string output;
  EXPECT_EQ(shell(DIMINISH_BIN_DIR "/diminishd --config " + shellQuote(file), output), 2) << output;
  EXPECT_NE(output.find(file + ":2:10: 'daemon.output' is not usable: unknown output 'ftp://x'"), std::string::npos) << output;
  EXPECT_NE(output.find(file + ":3:23: 'daemon.calibration_pattern' is not usable"), std::string::npos) << output;
  EXPECT_NE(output.find(file + ":4:16: 'daemon.replay_range' is not usable: the range '5:2' is empty"), std::string::npos) << output;
  EXPECT_FALSE(fs::exists(dir.path() + "/ctl.sock"));
  output.clear();
  EXPECT_EQ(shell(DIMINISH_BIN_DIR "/diminishd --print-config --set daemon.replay_range=x:3", output), 2) << output;
  EXPECT_NE(output.find("override 'daemon.replay_range=x:3'"), std::string::npos) << output;
}

// (9) An image-folder output stops at its size limit with a clear error; status names it once.
TEST(DaemonRobustness, AFileOutputStopsAtItsSizeLimit) {
  if (!fs::is_directory(kCube)) GTEST_SKIP() << "no " << kCube;
  TempDir dir;
  const std::string out = dir.path() + "/out/";
  std::vector<std::string> settings = settingsFor(dir, kCube);
  settings.push_back("daemon.output=\"file:" + out + "\"");
  settings.push_back("daemon.output_max_mib=1");
  const std::string socket = dir.path() + "/ctl.sock";
  DaemonProcess daemon(settings, dir.path() + "/daemon.log");
  json status;
  ASSERT_TRUE(waitForStatus(socket, [](const json& s) {
    for (const auto& d : s["degraded"]) if (d == "output-error") return true;
    return false;
  }, 60s, &status)) << status.dump() << daemon.log();
  EXPECT_NE(status["reasons"]["output-error"].get<std::string>().find("size limit of 1 MiB"), std::string::npos) << status.dump();
  EXPECT_EQ(status["output"], "file:" + out) << "no doubled slash";
  uintmax_t bytes = 0;
  for (const auto& entry : fs::directory_iterator(out)) bytes += entry.file_size();
  EXPECT_LT(bytes, uintmax_t(2) << 20);
  std::this_thread::sleep_for(500ms);
  uintmax_t later = 0;
  for (const auto& entry : fs::directory_iterator(out)) later += entry.file_size();
  EXPECT_EQ(later, bytes) << "nothing more is written";
  EXPECT_EQ(daemon.terminate(), 0) << daemon.log();
}

// The docs/daemon.md recipe (the block between its `recipe` markers), pasted into a shell as it
// stands: it must end with a diminished snapshot.
TEST(DaemonRecipe, TheDocumentedRecipeEndsWithADiminishedSnapshot) {
  if (!fs::is_directory(kCube)) GTEST_SKIP() << "no " << kCube;
  std::ifstream doc(DIMINISH_SOURCE_DIR "/docs/daemon.md");
  std::stringstream text;
  text << doc.rdbuf();
  const std::string all = text.str();
  const size_t begin = all.find("<!-- recipe: begin -->"), end = all.find("<!-- recipe: end -->");
  ASSERT_NE(begin, std::string::npos);
  ASSERT_NE(end, std::string::npos);
  std::string block = all.substr(begin, end - begin);
  block = block.substr(block.find("```\n") + 4);
  block = block.substr(0, block.find("```"));
  // Run from the source tree like the reader, with this build's binaries.
  block = std::regex_replace(block, std::regex("build/bin/"), DIMINISH_BIN_DIR "/");
  TempDir dir;
  // Traced (set -x), so that a failure says which step it stopped at, in its own process group,
  // which is killed whole (the daemon included) when it runs past 300 s: well within CTest's
  // timeout, so that this test reports what it saw instead of being killed silently (once in CI,
  // 2026-12-22, it ran past 600 s and left its daemon running).
  std::ofstream(dir.path() + "/recipe.sh") << "set -ex\n" << block;
  const std::string trace = dir.path() + "/recipe.out";
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    setpgid(0, 0);
    const int out = ::open(trace.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    dup2(out, 1);
    dup2(out, 2);
    if (chdir(DIMINISH_SOURCE_DIR) != 0) _exit(126);
    execl("/bin/bash", "bash", (dir.path() + "/recipe.sh").c_str(), static_cast<char*>(nullptr));
    _exit(127);
  }
  setpgid(pid, pid);
  int status = 0, rc = -1;
  const auto deadline = std::chrono::steady_clock::now() + 300s;
  while (waitpid(pid, &status, WNOHANG) == 0) {
    if (std::chrono::steady_clock::now() > deadline) {
      std::string stuck;
      shell(DIMINISH_BIN_DIR "/diminishctl --socket /tmp/dm/ctl.sock status --json", stuck);
      std::ofstream(trace, std::ios::app) << "\n--- still running after 300 s; status:\n" << stuck << "\n";
      kill(-pid, SIGKILL);
      waitpid(pid, &status, 0);
      status = -1;
      break;
    }
    std::this_thread::sleep_for(100ms);
  }
  if (status != -1 && WIFEXITED(status)) rc = WEXITSTATUS(status);
  kill(-pid, SIGKILL);  // whatever the recipe left running: its daemon, when a step failed
  std::string output;
  shell("cat " + shellQuote(trace), output);
  std::string log;
  shell("cat /tmp/dm.log", log);
  ASSERT_EQ(rc, 0) << output << "\n--- daemon log:\n" << log;
  EXPECT_NE(output.find("diminished: true"), std::string::npos) << output;
  EXPECT_NE(output.find("keyframes: 13"), std::string::npos) << output;
  EXPECT_NE(output.find("vertices: 430"), std::string::npos) << output;
  EXPECT_NE(output.find("triangles: 782"), std::string::npos) << output;
}

// diminishctl wait: started before the daemon, it waits for it to come up; --timeout may follow
// the subcommand.
TEST(DaemonRecipe, WaitWaitsForTheDaemonToComeUp) {
  if (!fs::is_directory(kCube)) GTEST_SKIP() << "no " << kCube;
  TempDir dir;
  const std::string socket = dir.path() + "/ctl.sock";
  std::string output;
  int rc = -1;
  std::thread waiter([&] {
    rc = shell(DIMINISH_BIN_DIR "/diminishctl --socket " + shellQuote(socket) + " wait idle --timeout 60", output);
  });
  std::this_thread::sleep_for(1s);
  DaemonProcess daemon(settingsFor(dir, kCube), dir.path() + "/daemon.log");
  waiter.join();
  EXPECT_EQ(rc, 0) << output << daemon.log();
  EXPECT_NE(output.find("waiting for the daemon"), std::string::npos) << output;
  std::string refused;
  EXPECT_EQ(shell(DIMINISH_BIN_DIR "/diminishctl --socket " + shellQuote(socket) + " wait redy", refused), 2) << refused;
  EXPECT_EQ(daemon.terminate(), 0) << daemon.log();
  std::string timed_out;
  EXPECT_EQ(shell(DIMINISH_BIN_DIR "/diminishctl --socket " + shellQuote(socket) + " wait ready --timeout 1", timed_out), 3)
      << timed_out;
}

// Found in CI: `wait idle` returned while the daemon was still opening its camera, and the
// recipe's `capture start` right after it was refused ("no camera: not open yet"). `wait idle`
// now also waits for the camera: with none to open it times out and says why.
TEST(DaemonRecipe, WaitIdleWaitsForTheCameraToo) {
  if (!fs::is_directory(kCube)) GTEST_SKIP() << "no " << kCube;  // for the model
  TempDir dir;
  makeCubeModel(dir);
  const std::string socket = dir.path() + "/ctl.sock";
  DaemonProcess daemon(settingsFor(dir, dir.path() + "/no-such-camera"), dir.path() + "/daemon.log");
  ASSERT_TRUE(waitForStatus(socket, [](const json& s) { return s["state"] == "idle"; }, 60s)) << daemon.log();
  std::string output;
  EXPECT_EQ(shell(DIMINISH_BIN_DIR "/diminishctl --socket " + shellQuote(socket) + " wait idle --timeout 2", output), 3)
      << output << daemon.log();
  EXPECT_NE(output.find("the camera not open"), std::string::npos) << output;
  // A state that needs no camera is still reached: a loaded model is ready.
  ASSERT_EQ(ctl(socket, "model load cube").rc, 0) << daemon.log();
  EXPECT_EQ(shell(DIMINISH_BIN_DIR "/diminishctl --socket " + shellQuote(socket) + " wait ready --timeout 30", output), 0)
      << output << daemon.log();
  EXPECT_EQ(daemon.terminate(), 0) << daemon.log();
}

// Found by the soak: after `diminish off` and `on`, status said "starting" for as long as the
// pipeline stayed in the state it had before (tracking), because only changes were reported and the
// daemon forgets the state when it leaves diminishing. The state is reported again on coming back.
TEST(DaemonStatus, TheTrackingStateIsReportedAgainAfterDiminishOffAndOn) {
  if (!fs::is_directory(kCube)) GTEST_SKIP() << "no " << kCube;
  TempDir dir;
  makeCubeModel(dir);
  const std::string socket = dir.path() + "/ctl.sock";
  std::vector<std::string> settings = settingsFor(dir, kCube);
  settings.push_back("daemon.replay_loop=true");
  settings.push_back("daemon.replay_range=\"0:30\"");  // the frames the model was made from: tracking holds
  DaemonProcess daemon(settings, dir.path() + "/daemon.log");
  ASSERT_TRUE(waitForStatus(socket, [](const json& s) { return s["source"]["open"] == true; }, 60s)) << daemon.log();
  ASSERT_EQ(ctl(socket, "model load cube").rc, 0) << daemon.log();
  ASSERT_EQ(ctl(socket, "roi set --base 0,0,1 --radius 0.05 --height 0.1").rc, 0);
  auto tracking = [](const json& s) { return s["state"] == "diminishing" && s["diminish"]["pipeline_state"] == "tracking"; };
  json status;
  for (int round = 0; round < 2; ++round) {
    ASSERT_EQ(ctl(socket, "diminish on").rc, 0);
    ASSERT_TRUE(waitForStatus(socket, tracking, 120s, &status)) << "round " << round << ": " << status.dump() << "\n" << daemon.log();
    ASSERT_EQ(ctl(socket, "diminish off").rc, 0);
  }
  EXPECT_EQ(daemon.terminate(), 0) << daemon.log();
}

}  // namespace
}  // namespace diminish::test
