#include <iostream>

#include "tools/diminish/commands.h"

namespace diminish::tool {

void addConfigCommand(CLI::App& app) {
  CLI::App* config = app.add_subcommand("config", "Show the effective settings");
  static bool print = false;
  config->add_flag("--print", print, "Print every option with its value and documentation");
  config->callback([] {
    if (!print) {
      std::cerr << "diminish: config needs --print\n";
      exitCode() = 2;
      return;
    }
    std::cout << printSettings(settings());
  });
}

}  // namespace diminish::tool
