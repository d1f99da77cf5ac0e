// diminish: the offline tool. Each capability adds its subcommand (see commands.h).
#include <iostream>

#include "algo/core/allocator_tuning.h"
#include "generated/build_config.h"
#include "tools/diminish/commands.h"

namespace diminish::tool {
int& exitCode() {
  static int code = 0;
  return code;
}

namespace {
std::string config_path;
std::vector<std::string> config_overrides;
}  // namespace

const Settings& settings() {
  static const Settings loaded = loadSettings(config_path, config_overrides);
  return loaded;
}
}  // namespace diminish::tool

int main(int argc, char** argv) {
  diminish::keepLargeAllocationsInHeap();  // before any thread: see allocator_tuning.h
  using namespace diminish::tool;
  CLI::App app{"diminish: pre-observation-based diminished reality, offline tool"};
  app.require_subcommand(1);
  app.set_version_flag("--version", DIMINISH_VERSION);
  app.add_option("--config", config_path, "Settings file (TOML; see config/diminish.toml)")->check(CLI::ExistingFile);
  app.add_option("--set", config_overrides, "Override one setting: section.key=value (repeatable)");
  addCaptureCommand(app);
  addModelCommand(app);
  addReplayCommand(app);
  addRunCommand(app);
  addEvalCommand(app);
  addSynthCommand(app);
  addConfigCommand(app);
  addBenchCommand(app);
  addRecordCommand(app);
  addReplayToV4l2Command(app);
  addCalibrateCommand(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const std::exception& e) {
    std::cerr << "diminish: " << e.what() << "\n";
    return 1;
  }
  return exitCode();
}
