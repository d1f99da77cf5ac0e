// The sequence files of `diminish eval` and `diminish bench reloc` (docs/eval.md): the built-in
// ones read, every bad field refused with the file and the field named, and on the shared data
// the checks that need the frames (blocks past the end, a reference that covers no capture
// frame). Then the commands themselves on a small real sequence file: the table and JSON come
// out, and a bad file writes nothing.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <set>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "tests/unit/cli_test_support.h"
#include "tools/diminish/eval_sequence.h"

using namespace diminish;
using namespace diminish::tool;
namespace fs = std::filesystem;

namespace {

fs::path writeFile(const std::string& name, const std::string& text) {
  const fs::path file = test::scratchFile("sequence-file", name);
  std::ofstream(file) << text;
  return file;
}

const std::string kStills = "name = \"dino\"\nsource = \"middlebury:${shared}/data/dino\"\nreference = \"dataset\"\n"
                            "capture = \"posed-stills\"\n";

// The error of reading `text` as a sequence file ("" when it reads).
std::string errorOf(const std::string& text) {
  const fs::path file = writeFile("bad.toml", text);
  const auto r = readSequenceFile(file, defaultPathVariables());
  return r ? "" : r.error();
}

bool haveSharedData() { return fs::exists(fs::path(DIMINISH_SHARED_DIR) / "data/dino/dino_par.txt"); }

}  // namespace

TEST(SequenceFile, TheBuiltInFilesRead) {
  const auto files = builtInSequenceFiles();
  ASSERT_EQ(files.size(), 5u);
  std::set<std::string> names;
  for (const fs::path& file : files) {
    const auto s = readSequenceFile(file, defaultPathVariables());
    if (!s && s.error().find("does not exist") != std::string::npos) GTEST_SKIP() << s.error();
    ASSERT_TRUE(s) << s.error();
    names.insert(s->name);
    EXPECT_FALSE(s->held_out.empty());
    if (s->posed_stills) {
      // Blocks of six consecutive views, at least three per set (the relocalization protocol).
      EXPECT_GE(s->held_out.size(), 3u) << file;
      for (const FrameBlock& b : s->held_out) EXPECT_EQ(b.end - b.begin, 6) << file;
    } else {
      EXPECT_FALSE(s->reference.empty()) << file;
      EXPECT_FALSE(s->points.empty()) << file;
    }
  }
  EXPECT_EQ(names, (std::set<std::string>{"cube", "cube-still", "kitti07", "templeRing", "dino"}));
}

TEST(SequenceFile, ReadsEveryField) {
  const fs::path dir = test::scratchFile("sequence-file", "frames");
  fs::create_directories(dir);
  std::ofstream(dir.parent_path() / "poses.txt") << "0 0 0 0 0 0 0 1\n";
  std::ofstream(dir.parent_path() / "points3D.txt") << "1 0 0 1 0 0 0 0\n";
  const fs::path file = writeFile("video.toml",
                                  "name = \"desk\"\nsource = \"frames\"\n"
                                  "intrinsics = { fx = 500, fy = 501, cx = 320, cy = 240, k1 = -0.1 }\n"
                                  "reference = \"poses.txt\"\npoints = \"points3D.txt\"\n"
                                  "capture = \"10:50\"\nheld_out = [\"0:10\", \"50:60\"]\nbox_width = 0.1\nmax_width = 640\n");
  const auto s = readSequenceFile(file, defaultPathVariables());
  ASSERT_TRUE(s) << s.error();
  EXPECT_EQ(s->name, "desk");
  EXPECT_EQ(fs::path(s->source), dir);  // relative to the file's folder
  ASSERT_TRUE(s->intrinsics);
  EXPECT_EQ(s->intrinsics->fx, 500);
  EXPECT_EQ(s->intrinsics->fy, 501);
  EXPECT_EQ(s->intrinsics->distortion[0], -0.1);
  EXPECT_EQ(s->intrinsics->width, 0);  // from the images when loaded
  EXPECT_EQ(s->reference, dir.parent_path() / "poses.txt");
  EXPECT_FALSE(s->posed_stills);
  EXPECT_EQ(s->capture.begin, 10);
  EXPECT_EQ(s->capture.end, 50);
  ASSERT_EQ(s->held_out.size(), 2u);
  EXPECT_EQ(s->held_out[1].text(), "50:60");
  EXPECT_EQ(s->box_width, 0.1);
  EXPECT_EQ(s->max_width, 640);
}

TEST(SequenceFile, RefusesBadFieldsNamingTheFileAndTheField) {
  if (!haveSharedData()) GTEST_SKIP() << "no shared data";
  struct Case {
    std::string text, field;
  };
  const std::string blocks = "held_out = [\"4:10\"]\n";
  const Case cases[] = {
      {"source = \"x\"\n", "name: missing"},
      {kStills.substr(0, kStills.find("capture")) + blocks, "capture: missing"},
      {kStills, "held_out: missing"},
      {kStills + "held_out = []\n", "held_out: must be a non-empty list"},
      {kStills + "held_out = [\"10:4\"]\n", "held_out[0]"},
      {kStills + "held_out = [\"4:\"]\n", "held_out[0]: \"4:\": give both ends"},
      {kStills + "held_out = [\"4:10\", \"8:14\"]\n", "held_out[1]: 8:14 overlaps held_out[0]"},
      {kStills + blocks + "box_width = 2\n", "box_width: must be a fraction"},
      {kStills + blocks + "box_widht = 0.1\n", "box_widht: not a field"},
      {kStills + blocks + "max_width = -3\n", "max_width"},
      {"name = \"a b\"\n" + kStills.substr(kStills.find("source")) + blocks, "name: must be a non-empty word"},
      {"name = \"x\"\nsource = \"${nowhere}/x\"\nreference = \"dataset\"\ncapture = \"posed-stills\"\n" + blocks,
       "source: unknown variable ${nowhere}"},
      {"name = \"x\"\nsource = \"/no/such/folder\"\nreference = \"dataset\"\ncapture = \"posed-stills\"\n" + blocks,
       "source: /no/such/folder does not exist"},
      {kStills.substr(0, kStills.find("reference")) + "reference = \"missing.txt\"\ncapture = \"posed-stills\"\n" + blocks,
       "reference: "},
      {kStills + blocks + "intrinsics = { fx = 500, cx = 1, cy = 1 }\n", "intrinsics.fy: missing"},
      {kStills + blocks + "intrinsics = { fx = 500, fy = 500, cx = 1, cy = 1, skew = 0 }\n", "intrinsics.skew: not an intrinsics field"},
      {kStills + blocks + "intrinsics = 3\n", "intrinsics: must be a file name or a table"},
      {"name = \"x\"\nsource = \"${shared}/data/kitti07/image_0\"\nreference = \"dataset\"\ncapture = \"0:20\"\n"
       "held_out = [\"15:25\"]\n",
       "held_out[0]: 15:25 overlaps the capture 0:20"},
      {kStills + "held_out = [\"4:10\"\n", "bad.toml:"},  // TOML syntax: the file and the line
  };
  for (const Case& c : cases) {
    const std::string why = errorOf(c.text);
    EXPECT_NE(why.find("bad.toml"), std::string::npos) << c.text << " -> " << why;
    EXPECT_NE(why.find(c.field), std::string::npos) << c.text << " -> " << why;
  }
}

TEST(SequenceFile, LoadingChecksTheBlocksAndTheReferenceAgainstTheFrames) {
  if (!haveSharedData()) GTEST_SKIP() << "no shared data";
  const auto load = [](const std::string& text) -> std::string {
    const auto s = readSequenceFile(writeFile("load.toml", text), defaultPathVariables());
    if (!s) return "read: " + s.error();
    try {
      const LoadedSequence l = loadSequence(*s, 0);
      return l.frames.empty() ? "no frames" : "";
    } catch (const std::exception& e) {
      return e.what();
    }
  };
  EXPECT_EQ(load(kStills + "held_out = [\"4:10\"]\n"), "");
  EXPECT_NE(load(kStills + "held_out = [\"44:50\"]\n").find("held_out[0]: 44:50 reaches past the last of the 48 frames"),
            std::string::npos);
  // A trajectory that covers no capture frame: nothing maps the model's frame to the reference.
  const fs::path poses = writeFile("late-poses.txt", "150 0 0 0 0 0 0 1\n151 0 0 1 0 0 0 1\n");
  const std::string video = "name = \"k\"\nsource = \"${shared}/data/kitti07/image_0\"\n"
                            "intrinsics = { fx = 707.0912, fy = 707.0912, cx = 601.8873, cy = 183.1104 }\n"
                            "reference = \"" + poses.string() + "\"\npoints = \"${shared}/data/kitti07/colmap/points3D.txt\"\n"
                            "capture = \"0:20\"\nheld_out = [\"150:152\"]\n";
  const std::string why = load(video);
  EXPECT_NE(why.find("load.toml: reference: covers 0 of the capture frames 0:20"), std::string::npos) << why;
  // Held-out frames without a reference pose cannot be scored.
  const std::string uncovered = video.substr(0, video.find("held_out")) + "held_out = [\"30:40\"]\n";
  EXPECT_NE(load(uncovered).find("reference: covers"), std::string::npos);
}

// The commands, through the CLI as a user runs them.
TEST(SequenceFileCli, EvalAndBenchRelocRunOnASequenceFileAndABadFileWritesNothing) {
  if (!haveSharedData()) GTEST_SKIP() << "no shared data";
  const fs::path json = test::scratchFile("sequence-file", "eval.json");
  fs::remove(json);
  const fs::path bad = writeFile("bad-cli.toml", kStills + "held_out = [\"44:50\"]\n");
  test::Ran r = test::run("eval --sequence-file " + bad.string() + " --json " + json.string());
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.output.find("bad-cli.toml: held_out[0]"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(json));
  r = test::run("bench reloc --sequence-file " + bad.string());
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.output.find("bad-cli.toml: held_out[0]"), std::string::npos) << r.output;

  // Two held-out views of templeRing, unlit: small enough for a unit test.
  const fs::path good = writeFile("temple.toml",
                                  "name = \"temple\"\nsource = \"middlebury:${shared}/data/templeRing\"\nreference = \"dataset\"\n"
                                  "capture = \"posed-stills\"\nheld_out = [\"20:22\"]\n");
  r = test::run("eval --no-lighting --sequence-file " + good.string() + " --json " + json.string());
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("| IBR at reference poses |"), std::string::npos) << r.output;
  std::ifstream in(json);
  const nlohmann::json table = nlohmann::json::parse(in);
  ASSERT_TRUE(table.contains("temple")) << table.dump();
  const auto& entry = table["temple"];
  EXPECT_EQ(entry["frames"], 2);
  EXPECT_EQ(entry["held_out"], nlohmann::json::array({"20:22"}));
  for (const char* m : {"diminish", "no photometric", "nearest keyframe", "IBR at reference poses", "Telea", "Navier-Stokes"})
    EXPECT_GT(entry["methods"][m]["psnr_mask_db"].get<double>(), 0) << m;
  const auto& d = entry["methods"]["diminish"];
  EXPECT_EQ(d["frames_lost"].get<int>() + d["frames_diminished"].get<int>(), 2);

  r = test::run("bench reloc --no-lighting --sequence-file " + good.string());
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("| temple | relocalizer | 2 |"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("| temple | pipeline | 2 |"), std::string::npos) << r.output;
}
