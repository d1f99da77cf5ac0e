// The appliance end to end, driven only through diminishctl: diminishd replays the real ViSP cube
// sequence (Debian visp-images-data) step by step; a capture on frames 0-55 builds the model, it
// is saved, the daemon restarts and reloads it; a textured box is pasted into frames 56-79 (the
// recording has no object; tests/integration/make_occluded_sequence.cpp, as `diminish run
// --paste-box` does), the daemon replays those with the box's bounding cylinder as the ROI and
// diminishes it, and the snapshot's output inside the box is scored against the untouched frame.
// Then SIGTERM in the middle of a save: a clean exit, and the model is intact.
#include <filesystem>
#include <algorithm>
#include <cmath>
#include <iostream>
#include <fstream>
#include <thread>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "tests/integration/daemon_harness.h"

namespace diminish::test {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

const std::string kCube = DIMINISH_VISP_IMAGES_DIR "/cube";
const std::string kIntrinsics = DIMINISH_SOURCE_DIR "/config/demo/visp-cube-intrinsics.txt";

// PSNR (dB) of `a` against `b` inside `mask`, both compared as grey.
double maskedPsnr(const cv::Mat& a, const cv::Mat& b, const cv::Mat& mask) {
  cv::Mat ga, gb;
  if (a.channels() == 3) cv::cvtColor(a, ga, cv::COLOR_BGR2GRAY); else ga = a;
  if (b.channels() == 3) cv::cvtColor(b, gb, cv::COLOR_BGR2GRAY); else gb = b;
  double sum = 0;
  size_t count = 0;
  for (int y = 0; y < mask.rows; ++y)
    for (int x = 0; x < mask.cols; ++x)
      if (mask.at<uchar>(y, x)) {
        const double d = double(ga.at<uchar>(y, x)) - double(gb.at<uchar>(y, x));
        sum += d * d;
        ++count;
      }
  if (count == 0) return NAN;
  return 10 * std::log10(255.0 * 255.0 / std::max(sum / double(count), 1e-12));
}

// A snapshot scored inside the pasted box (diminish_occluded_sequence's OUT folder `occluded`)
// against the untouched frame; `first` is the recording's index of the replay's frame 0.
struct SnapshotScore {
  std::string frame;  // "000016.png"
  bool read = false;  // every image was there
  int box_pixels = 0;
  cv::Mat mask;       // the box in that frame
  double output_db = NAN, input_db = NAN;
};
SnapshotScore scoreSnapshot(const CtlResult& shot, const std::string& occluded, int64_t first) {
  SnapshotScore score;
  char name[32];
  std::snprintf(name, sizeof name, "%06lld.png", static_cast<long long>(first + shot.data["source_index"].get<int64_t>()));
  score.frame = name;
  const cv::Mat output = cv::imread(shot.data["output"].get<std::string>(), cv::IMREAD_UNCHANGED);
  const cv::Mat input = cv::imread(shot.data["input"].get<std::string>(), cv::IMREAD_UNCHANGED);
  const cv::Mat untouched = cv::imread(occluded + "/untouched/" + name, cv::IMREAD_GRAYSCALE);
  score.mask = cv::imread(occluded + "/mask/" + name, cv::IMREAD_GRAYSCALE);
  score.read = !(output.empty() || input.empty() || untouched.empty() || score.mask.empty());
  if (!score.read) return score;
  score.box_pixels = cv::countNonZero(score.mask);
  score.output_db = maskedPsnr(output, untouched, score.mask);
  score.input_db = maskedPsnr(input, untouched, score.mask);
  return score;
}

std::vector<std::string> daemonSettings(const TempDir& dir, const std::string& source, const std::string& range) {
  return {"store.state_dir=\"" + dir.path() + "/state\"", "daemon.socket=\"" + dir.path() + "/ctl.sock\"",
          "daemon.source=\"" + source + "\"",               "daemon.intrinsics=\"" + kIntrinsics + "\"",
          "daemon.replay_mode=\"step\"",                    "daemon.replay_range=\"" + range + "\"",
          "daemon.output=\"null\""};
}

std::string context(DaemonProcess& daemon, const CtlResult& r) { return r.output + "\n--- daemon log:\n" + daemon.log(); }

TEST(DaemonLifecycle, CaptureSaveRestartDiminishSnapshot) {
  if (!fs::is_directory(kCube)) GTEST_SKIP() << "no " << kCube << " (apt-get install visp-images-data)";
  TempDir dir;
  const std::string socket = dir.path() + "/ctl.sock";
  const std::string state = dir.path() + "/state";

  // 1. Capture on frames 0-55 and save.
  size_t keyframes = 0;
  {
    DaemonProcess daemon(daemonSettings(dir, kCube, "0:56"), dir.path() + "/daemon-1.log");
    json status;
    ASSERT_TRUE(waitForStatus(socket, [](const json& s) { return s["source"]["open"] == true; }, std::chrono::seconds(60), &status))
        << daemon.log();
    EXPECT_EQ(status["state"], "idle");
    const CtlResult start = ctl(socket, "capture start");
    ASSERT_EQ(start.rc, 0) << context(daemon, start);
    // The step replay ends after frame 55, which ends the capture and builds the model.
    ASSERT_TRUE(waitForStatus(socket, [](const json& s) { return s["state"] == "ready"; }, std::chrono::seconds(600), &status))
        << status.dump() << "\n" << daemon.log();
    ASSERT_TRUE(status["model"].is_object()) << status.dump();
    EXPECT_TRUE(status["model"]["unsaved"].get<bool>());
    keyframes = status["model"]["keyframes"].get<size_t>();
    EXPECT_GE(keyframes, 3u);
    const CtlResult save = ctl(socket, "model save cube");
    ASSERT_EQ(save.rc, 0) << context(daemon, save);
    EXPECT_TRUE(fs::exists(state + "/models/cube.t3dm"));
    const CtlResult bad = ctl(socket, "model save sub/../../escape");
    EXPECT_EQ(bad.rc, 1) << bad.output;
    EXPECT_NE(bad.output.find("no paths"), std::string::npos) << bad.output;
    EXPECT_FALSE(fs::exists(dir.path() + "/escape.t3dm"));
    EXPECT_EQ(daemon.terminate(), 0) << daemon.log();
  }

  // 2. The occluded frames 56-79, with poses from a clean pass over the saved model.
  const std::string occluded = dir.path() + "/occluded";
  {
    const std::string command = std::string(DIMINISH_TEST_BIN_DIR "/diminish_occluded_sequence ") + shellQuote(kCube) + " " +
                                shellQuote(kIntrinsics) + " " + shellQuote(state + "/models/cube.t3dm") + " 56 80 270,200,70,90 " +
                                shellQuote(occluded) + " 2>&1";
    ASSERT_EQ(std::system(command.c_str()), 0) << command;
  }
  json roi_file;
  std::ifstream(occluded + "/roi.json") >> roi_file;

  // 3. Restart on the occluded frames: the model comes back; diminish the box.
  {
    DaemonProcess daemon(daemonSettings(dir, occluded + "/occluded", ""), dir.path() + "/daemon-2.log");
    json status;
    ASSERT_TRUE(waitForStatus(socket, [](const json& s) { return s["state"] == "ready"; }, std::chrono::seconds(120), &status))
        << status.dump() << "\n" << daemon.log();
    EXPECT_EQ(status["model"]["name"], "cube");
    EXPECT_EQ(status["model"]["keyframes"].get<size_t>(), keyframes);
    const CtlResult set = ctl(socket, "roi set --rois " + shellQuote(roi_file["rois"].dump()));
    ASSERT_EQ(set.rc, 0) << context(daemon, set);
    const CtlResult on = ctl(socket, "diminish on");
    ASSERT_EQ(on.rc, 0) << context(daemon, on);
    ASSERT_TRUE(waitForStatus(socket, [](const json& s) { return s["source"]["ended"] == true; }, std::chrono::seconds(300), &status))
        << status.dump() << "\n" << daemon.log();
    EXPECT_EQ(status["state"], "diminishing");
    EXPECT_GT(status["diminish"]["frames_diminished"].get<int>(), 12) << status.dump();
    // What the soak watches: the latency window holds the frames processed so far (up to its
    // 512), its quantiles are ordered, and the renderer's keyframe textures are counted.
    const json& latency = status["source"]["latency"];
    EXPECT_EQ(latency["frames"].get<int64_t>(), std::min<int64_t>(512, status["source"]["frames_processed"].get<int64_t>()))
        << status.dump();
    EXPECT_GT(latency["p50_ms"].get<double>(), 0.0);
    EXPECT_LE(latency["p50_ms"].get<double>(), latency["p99_ms"].get<double>());
    EXPECT_LE(latency["p99_ms"].get<double>(), latency["max_ms"].get<double>());
    EXPECT_GT(status["source"]["texture_bytes"].get<int64_t>(), 0) << status.dump();
    // The memory the soak tells a leak from fragmentation by (0 heap under a sanitizer's malloc).
    EXPECT_GT(status["memory"]["rss_bytes"].get<int64_t>(), 0) << status.dump();
    EXPECT_GE(status["memory"]["heap_in_use_bytes"].get<int64_t>(), 0) << status.dump();
    EXPECT_GE(status["memory"]["heap_free_bytes"].get<int64_t>(), 0) << status.dump();
    const CtlResult shot = ctl(socket, "snapshot last");
    ASSERT_EQ(shot.rc, 0) << context(daemon, shot);
    EXPECT_TRUE(shot.data["diminished"].get<bool>()) << shot.output;
    const SnapshotScore score = scoreSnapshot(shot, occluded, 56);
    ASSERT_TRUE(score.read) << score.frame;
    ASSERT_GT(score.box_pixels, 500) << "the box should cover part of frame " << score.frame;
    std::cout << "inside the box, frame " << score.frame << ": output " << score.output_db << " dB, input with the box "
              << score.input_db << " dB\n";
    EXPECT_GT(score.output_db, 18.0);
    EXPECT_GT(score.output_db, score.input_db + 6.0);
    // An ROI placed by pixel, through the last frame's depth.
    const CtlResult place = ctl(socket, "roi place 200 150 --append");
    EXPECT_EQ(place.rc, 0) << context(daemon, place);
    EXPECT_EQ(ctl(socket, "status").data["rois"].size(), 2u);
    EXPECT_EQ(ctl(socket, "diminish off").rc, 0);
    EXPECT_EQ(daemon.terminate(), 0) << daemon.log();
  }

  // 4. SIGTERM during a save over the same name: a clean exit, and the model is intact.
  {
    DaemonProcess daemon(daemonSettings(dir, occluded + "/occluded", ""), dir.path() + "/daemon-3.log");
    json status;
    ASSERT_TRUE(waitForStatus(socket, [](const json& s) { return s["state"] == "ready"; }, std::chrono::seconds(120), &status))
        << daemon.log();
    EXPECT_EQ(status["rois"].size(), 2u) << "the ROIs persist across restarts";
    RawClient client(socket);
    ASSERT_TRUE(client.connected());
    ASSERT_TRUE(client.readJson().has_value());  // the version object
    ASSERT_TRUE(client.sendRaw(R"({"id":1,"cmd":"model.save","name":"cube"})" "\n"));
    // SIGTERM once the save has started (the daemon logs it when it hands the save to its worker).
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
    while (daemon.log().find("saving the model as 'cube'") == std::string::npos && std::chrono::steady_clock::now() < deadline)
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    EXPECT_EQ(daemon.terminate(), 0) << daemon.log();
    const std::string log = daemon.log();
    EXPECT_NE(log.find("saving the model as 'cube'"), std::string::npos) << log;
    std::cout << "SIGTERM during the save: "
              << (log.find("finishing the work in progress") != std::string::npos ? "the save was in progress"
                                                                                   : "the save had already finished")
              << "\n";
  }
  {
    DaemonProcess daemon(daemonSettings(dir, occluded + "/occluded", ""), dir.path() + "/daemon-4.log");
    json status;
    ASSERT_TRUE(waitForStatus(socket, [](const json& s) { return s["state"] == "ready"; }, std::chrono::seconds(120), &status))
        << status.dump() << "\n" << daemon.log();
    EXPECT_EQ(status["model"]["name"], "cube");
    EXPECT_EQ(status["model"]["keyframes"].get<size_t>(), keyframes);
    const CtlResult info = ctl(socket, "model info cube");
    EXPECT_EQ(info.rc, 0) << info.output;
    for (const auto& entry : fs::directory_iterator(state + "/models"))
      EXPECT_NE(entry.path().extension(), ".partial") << entry.path();
    const CtlResult list = ctl(socket, "model list");
    ASSERT_EQ(list.rc, 0);
    EXPECT_EQ(list.data["models"].size(), 1u) << list.output;
    EXPECT_EQ(daemon.terminate(), 0) << daemon.log();
  }
}

// A still camera (issue 20), through the socket alone: the cube's still frames 0-11 captured
// (the progress says still), the still-camera model saved and reloaded, and a box pasted into the
// still frames 12-16 diminished.
TEST(DaemonLifecycle, AStillCameraIsCapturedSavedAndDiminished) {
  if (!fs::is_directory(kCube)) GTEST_SKIP() << "no " << kCube << " (apt-get install visp-images-data)";
  TempDir dir;
  const std::string socket = dir.path() + "/ctl.sock";
  const std::string state = dir.path() + "/state";
  {
    DaemonProcess daemon(daemonSettings(dir, kCube, "0:12"), dir.path() + "/daemon-1.log");
    json status;
    ASSERT_TRUE(waitForStatus(socket, [](const json& s) { return s["source"]["open"] == true; }, std::chrono::seconds(60), &status))
        << daemon.log();
    ASSERT_EQ(ctl(socket, "capture start").rc, 0) << daemon.log();
    ASSERT_TRUE(waitForStatus(socket, [](const json& s) { return s["state"] == "ready"; }, std::chrono::seconds(300), &status))
        << status.dump() << "\n" << daemon.log();
    EXPECT_EQ(status["model"]["keyframes"].get<size_t>(), 1u) << status.dump();
    ASSERT_EQ(ctl(socket, "model save still").rc, 0) << daemon.log();
    const CtlResult info = ctl(socket, "model info still");
    ASSERT_EQ(info.rc, 0) << context(daemon, info);
    EXPECT_EQ(info.data["camera_motion"], "still") << info.output;
    EXPECT_NE(daemon.log().find("still camera: 1 keyframe"), std::string::npos) << daemon.log();
    EXPECT_EQ(daemon.terminate(), 0) << daemon.log();
  }
  const std::string occluded = dir.path() + "/occluded";
  {
    const std::string command = std::string(DIMINISH_TEST_BIN_DIR "/diminish_occluded_sequence ") + shellQuote(kCube) + " " +
                                shellQuote(kIntrinsics) + " " + shellQuote(state + "/models/still.t3dm") +
                                " 12 17 200,170,50,60 " + shellQuote(occluded) + " 2>&1";
    ASSERT_EQ(std::system(command.c_str()), 0) << command;
  }
  json roi_file;
  std::ifstream(occluded + "/roi.json") >> roi_file;
  {
    DaemonProcess daemon(daemonSettings(dir, occluded + "/occluded", ""), dir.path() + "/daemon-2.log");
    json status;
    ASSERT_TRUE(waitForStatus(socket, [](const json& s) { return s["state"] == "ready"; }, std::chrono::seconds(120), &status))
        << status.dump() << "\n" << daemon.log();
    EXPECT_EQ(status["model"]["name"], "still");
    ASSERT_EQ(ctl(socket, "roi set --rois " + shellQuote(roi_file["rois"].dump())).rc, 0) << daemon.log();
    ASSERT_EQ(ctl(socket, "diminish on").rc, 0) << daemon.log();
    ASSERT_TRUE(waitForStatus(socket, [](const json& s) { return s["source"]["ended"] == true; }, std::chrono::seconds(300), &status))
        << status.dump() << "\n" << daemon.log();
    EXPECT_GE(status["diminish"]["frames_diminished"].get<int>(), 3) << status.dump();
    // The camera was not knocked: the view is where it was captured.
    ASSERT_TRUE(status["diminish"].contains("still_view_shift_px")) << status.dump();
    EXPECT_GE(status["diminish"]["still_view_shift_px"].get<double>(), 0.0);
    EXPECT_LT(status["diminish"]["still_view_shift_px"].get<double>(), 1.0) << status.dump();
    std::cout << "still camera: the picture moved " << status["diminish"]["still_view_shift_px"].get<double>() << " px\n";
    // Nor was it zoomed: the focal length is the calibration's.
    ASSERT_TRUE(status["diminish"].contains("focal_scale")) << status.dump();
    EXPECT_NEAR(status["diminish"]["focal_scale"].get<double>(), 1.0, 0.005) << status.dump();
    const CtlResult shot = ctl(socket, "snapshot last");
    ASSERT_EQ(shot.rc, 0) << context(daemon, shot);
    EXPECT_TRUE(shot.data["diminished"].get<bool>()) << shot.output;
    const SnapshotScore score = scoreSnapshot(shot, occluded, 12);
    ASSERT_TRUE(score.read) << score.frame;
    ASSERT_GT(score.box_pixels, 500) << "the box should cover part of frame " << score.frame;
    std::cout << "still camera, inside the box, frame " << score.frame << ": output " << score.output_db
              << " dB, input with the box " << score.input_db << " dB\n";
    EXPECT_GT(score.output_db, 25.0);
    EXPECT_GT(score.output_db, score.input_db + 10.0);

    // The same box marked as an installer of a fixed camera would: an ellipse drawn around it on
    // the picture (roi.region, placed through the last frame's depth), then the frames replayed.
    cv::Mat points;
    cv::findNonZero(score.mask, points);
    const cv::Rect box = cv::boundingRect(points);
    const json ellipse = {{"centre", {box.x + box.width / 2.0, box.y + box.height / 2.0}},
                          {"radii", {box.width / std::sqrt(2.0) + 6, box.height / std::sqrt(2.0) + 6}}};
    const CtlResult region = ctl(socket, "roi region --ellipse " + shellQuote(ellipse.dump()));
    ASSERT_EQ(region.rc, 0) << context(daemon, region);
    ASSERT_TRUE(region.data["roi"].contains("outline")) << region.output;
    EXPECT_EQ(region.data["count"], 1) << region.output;
    const CtlResult bad = ctl(socket, "roi region --polygon '[[1,2],[3,4]]'");
    EXPECT_EQ(bad.rc, 1) << bad.output;
    EXPECT_NE(bad.output.find("3 to 256 points"), std::string::npos) << bad.output;
    const CtlResult grow = ctl(socket, "roi adjust --radius-delta 0.1");
    EXPECT_EQ(grow.rc, 1) << grow.output;
    EXPECT_NE(grow.output.find("can only be moved"), std::string::npos) << grow.output;
    const int64_t diminished_before = status["diminish"]["frames_diminished"].get<int64_t>();
    ASSERT_EQ(ctl(socket, "replay 0:5").rc, 0) << daemon.log();
    ASSERT_TRUE(waitForStatus(socket, [&](const json& s) {
      return s["source"]["ended"] == true && s["diminish"]["frames_diminished"].get<int64_t>() >= diminished_before + 3;
    }, std::chrono::seconds(300), &status)) << status.dump() << "\n" << daemon.log();
    ASSERT_EQ(status["rois"].size(), 1u) << status.dump();
    EXPECT_TRUE(status["rois"][0].contains("outline")) << status.dump();
    const CtlResult shot2 = ctl(socket, "snapshot region");
    ASSERT_EQ(shot2.rc, 0) << context(daemon, shot2);
    EXPECT_TRUE(shot2.data["diminished"].get<bool>()) << shot2.output;
    const SnapshotScore region_score = scoreSnapshot(shot2, occluded, 12);
    ASSERT_TRUE(region_score.read) << region_score.frame;
    std::cout << "still camera, ellipse drawn around the box, frame " << region_score.frame << ": output "
              << region_score.output_db << " dB, input with the box " << region_score.input_db << " dB\n";
    EXPECT_GT(region_score.output_db, 25.0);
    EXPECT_GT(region_score.output_db, region_score.input_db + 10.0);
    EXPECT_EQ(daemon.terminate(), 0) << daemon.log();
  }
}

}  // namespace
}  // namespace diminish::test
