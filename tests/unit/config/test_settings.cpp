#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "config/settings.h"
#include "tests/unit/scratch_files.h"

using namespace diminish;

namespace {

std::string writeTemp(const std::string& name, const std::string& text) {
  // Two runs of the suite at once must not read each other's half-written files.
  const auto path = test::scratchFile("diminish-settings", name);
  std::ofstream(path) << text;
  return path.string();
}

std::string readFile(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

}  // namespace

TEST(Settings, DefaultFileDocumentsEveryOptionWithItsDefault) {
  const std::string file = std::string(DIMINISH_SOURCE_DIR) + "/config/diminish.toml";
  const std::string text = readFile(file);
  // The body after the header comment is exactly what printSettings gives for the defaults.
  const std::string printed = printSettings(Settings{});
  ASSERT_NE(text.find(printed), std::string::npos) << "config/diminish.toml is out of date; expected:\n"
                                                   << printed;
  const Settings loaded = loadSettings(file);
  EXPECT_EQ(loaded.store.max_image_width, Settings{}.store.max_image_width);
}

TEST(Settings, ReadsValuesAndOverrides) {
  const auto path = writeTemp("diminish-settings-ok.toml", "[store]\nmax_image_width = 1024\n");
  Settings s = loadSettings(path);
  EXPECT_EQ(s.store.max_image_width, 1024);
  EXPECT_EQ(s.store.max_image_height, Settings{}.store.max_image_height);
  s = loadSettings(path, {"store.max_image_width=2048", "store.max_image_height=600"});
  EXPECT_EQ(s.store.max_image_width, 2048);
  EXPECT_EQ(s.store.max_image_height, 600);
  // Printed settings parse back to the same values.
  const auto printed = writeTemp("diminish-settings-printed.toml", printSettings(s));
  const Settings again = loadSettings(printed);
  EXPECT_EQ(again.store.max_image_width, 2048);
  EXPECT_EQ(again.store.max_image_height, 600);
}

TEST(Settings, ErrorsCarryFilePositions) {
  const auto path = writeTemp("diminish-settings-bad.toml",
                              "[store]\nmax_image_width = \"big\"\n\nmax_image_hieght = 5\nmax_image_height = 3\n");
  try {
    loadSettings(path);
    FAIL() << "expected a SettingsError";
  } catch (const SettingsError& e) {
    ASSERT_EQ(e.problems().size(), 3u) << e.what();
    EXPECT_NE(e.problems()[0].find(path + ":2:"), std::string::npos) << e.problems()[0];
    EXPECT_NE(e.problems()[0].find("must be an integer"), std::string::npos);
    EXPECT_NE(e.problems()[1].find(path + ":4:"), std::string::npos) << e.problems()[1];
    EXPECT_NE(e.problems()[1].find("unknown option 'store.max_image_hieght'"), std::string::npos);
    EXPECT_NE(e.problems()[2].find("16..65536"), std::string::npos);
  }
}

// A float where an integer belongs is refused before it is converted: toml++ casts it, which is
// undefined for 8e92 (found by fuzz_config).
TEST(Settings, AFloatForAnIntegerIsRefusedNotConverted) {
  for (const char* value : {"8e92", "640.0", "-1e300"}) {
    const auto path = writeTemp("diminish-settings-float.toml", std::string("[store]\nmax_image_width = ") + value + "\n");
    try {
      loadSettings(path);
      ADD_FAILURE() << "accepted " << value;
    } catch (const SettingsError& e) {
      ASSERT_EQ(e.problems().size(), 1u) << e.what();
      EXPECT_NE(e.problems()[0].find("must be an integer"), std::string::npos) << e.problems()[0];
    }
  }
}

TEST(Settings, SyntaxErrorAndBadOverride) {
  const auto path = writeTemp("diminish-settings-syntax.toml", "[store\nmax_image_width = 3\n");
  EXPECT_THROW(loadSettings(path), SettingsError);
  try {
    loadSettings("", {"nodot=3", "store.max_image_width=abc"});
    FAIL();
  } catch (const SettingsError& e) {
    ASSERT_EQ(e.problems().size(), 2u);
    EXPECT_NE(e.problems()[0].find("expected section.key=value"), std::string::npos);
    EXPECT_NE(e.problems()[1].find("must be an integer"), std::string::npos);
  }
  EXPECT_THROW(loadSettings("/nonexistent/diminish.toml"), SettingsError);
}

// Checks passed in by the program that uses an option (the daemon's output spec, pattern, range):
// a value they refuse is reported with its file:line, from a file and from an override.
TEST(Settings, OptionChecksReportWithFilePositions) {
  const std::vector<OptionCheck> checks = {
      {"daemon.output", [](const std::string& v) { return v.starts_with("ftp:") ? std::string("no FTP here") : std::string(); }}};
  const auto path = writeTemp("diminish-settings-checked.toml", "[daemon]\nsocket = \"/tmp/s\"\noutput = \"ftp://x\"\n");
  try {
    loadSettings(path, {}, checks);
    FAIL() << "expected a SettingsError";
  } catch (const SettingsError& e) {
    ASSERT_EQ(e.problems().size(), 1u) << e.what();
    EXPECT_EQ(e.problems()[0], path + ":3:10: 'daemon.output' is not usable: no FTP here");
  }
  EXPECT_NO_THROW(loadSettings(path)) << "without the check the schema alone accepts any text";
  EXPECT_THROW(loadSettings("", {"daemon.output=ftp://y"}, checks), SettingsError);
  EXPECT_THROW(loadSettings("", {}, {{"daemon.no_such_option", [](const std::string&) { return std::string(); }}}),
               std::logic_error);
}
