// diminishd: the appliance daemon (docs/daemon.md). `diminishd --config FILE [--set key=value]...
// [--print-config]`.
#include <iostream>

#include <CLI/CLI.hpp>

#include "algo/core/allocator_tuning.h"
#include "config/settings.h"
#include "daemon/daemon.h"
#include "daemon/option_checks.h"
#include "generated/build_config.h"

int main(int argc, char** argv) {
  diminish::keepLargeAllocationsInHeap();  // before any thread: see allocator_tuning.h
  diminish::daemon::blockDaemonSignals();  // before any thread exists (the daemon's worker starts in its constructor)
  CLI::App app{"diminishd: the diminished-reality appliance daemon (docs/daemon.md)"};
  std::string config_file;
  std::vector<std::string> overrides;
  bool print_config = false, version = false;
  app.add_option("-c,--config", config_file, "Configuration file (TOML; config/diminish.toml documents every option)");
  app.add_option("--set", overrides, "Override one option: section.key=value (repeatable)");
  app.add_flag("--print-config", print_config, "Print the effective configuration and exit");
  app.add_flag("--version", version, "Print the version and exit");
  CLI11_PARSE(app, argc, argv);
  if (version) {
    std::cout << "diminishd " << DIMINISH_VERSION << "\n";
    return 0;
  }
  diminish::Settings settings;
  try {
    settings = diminish::loadSettings(config_file, overrides, diminish::daemon::daemonOptionChecks());
  } catch (const std::exception& e) {
    std::cerr << "diminishd: " << e.what() << "\n";
    return 2;
  }
  if (print_config) {
    std::cout << diminish::printSettings(settings);
    return 0;
  }
  try {
    diminish::daemon::Daemon daemon(std::move(settings));
    return daemon.run();
  } catch (const std::exception& e) {
    std::cerr << "diminishd: " << e.what() << "\n";
    return 1;
  }
}
