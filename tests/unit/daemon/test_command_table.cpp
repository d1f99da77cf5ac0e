// The command table is the one list of commands: docs/protocol.md must describe exactly its
// commands and their fields, and its permission rule must match the table's.
#include <fstream>
#include <regex>
#include <set>
#include <sstream>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "daemon/command_table.h"

namespace diminish::daemon {
namespace {

using nlohmann::json;

std::string protocolDoc() {
  std::ifstream in(DIMINISH_SOURCE_DIR "/docs/protocol.md");
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

// The "### a / b — ..." sections of the Commands part: each command name it documents, with the
// section's text.
std::map<std::string, std::string> documentedCommands(const std::string& doc) {
  std::map<std::string, std::string> sections;
  const std::string commands = doc.substr(doc.find("## Commands"), doc.find("## Events") - doc.find("## Commands"));
  const std::regex heading("^### (.+?)(?: — .*)?$");
  std::stringstream lines(commands);
  std::vector<std::string> current;
  for (std::string line; std::getline(lines, line);) {
    std::smatch m;
    if (std::regex_match(line, m, heading)) {
      current.clear();
      std::stringstream names(m[1].str());
      for (std::string name; std::getline(names, name, '/');) {
        name.erase(0, name.find_first_not_of(' '));
        name.erase(name.find_last_not_of(' ') + 1);
        current.push_back(name);
        sections[name];
      }
      continue;
    }
    for (const std::string& name : current) sections[name] += line + "\n";
  }
  return sections;
}

TEST(CommandTable, ProtocolDocDescribesExactlyTheTablesCommandsAndFields) {
  const std::map<std::string, std::string> documented = documentedCommands(protocolDoc());
  std::set<std::string> in_table;
  for (const CommandSpec& spec : commandTable()) {
    in_table.insert(spec.name);
    const auto section = documented.find(spec.name);
    ASSERT_NE(section, documented.end()) << "docs/protocol.md has no section for " << spec.name;
    for (const CommandField& f : spec.fields)
      EXPECT_NE(section->second.find(f.name), std::string::npos) << spec.name << ": field '" << f.name << "' is not documented";
  }
  for (const auto& [name, text] : documented) EXPECT_TRUE(in_table.count(name)) << "docs/protocol.md documents " << name << ", not in the table";
}

TEST(CommandTable, ReadOnlyCommandsAreTheOnesTheDocNames) {
  const std::string doc = protocolDoc();
  const size_t at = doc.find("may run only");
  ASSERT_NE(at, std::string::npos);
  const std::string sentence = doc.substr(at, doc.find(';', at) - at);
  std::set<std::string> named;
  const std::regex code("`([a-z.]+)`");
  for (auto it = std::sregex_iterator(sentence.begin(), sentence.end(), code); it != std::sregex_iterator(); ++it) named.insert((*it)[1]);
  std::set<std::string> read_only;
  for (const CommandSpec& spec : commandTable())
    if (!spec.changes_state) read_only.insert(spec.name);
  EXPECT_EQ(named, read_only);
}

TEST(CommandTable, EachCommandOnceWithItsOwnIdAndCliWords) {
  std::set<std::string> names, cli;
  std::set<Command> ids;
  for (const CommandSpec& spec : commandTable()) {
    EXPECT_TRUE(names.insert(spec.name).second) << spec.name;
    EXPECT_TRUE(ids.insert(spec.id).second) << spec.name;
    EXPECT_TRUE(cli.insert(spec.cli).second) << spec.cli;
    EXPECT_EQ(findCommand(spec.name), &spec);
  }
  EXPECT_EQ(findCommand("no.such.command"), nullptr);
}

TEST(CommandTable, RequestFieldsAreCheckedAgainstTheirTypes) {
  const CommandSpec& place = *findCommand("roi.place");
  EXPECT_EQ(requestFieldError(place, json{{"x", 1}, {"y", 2.5}}), "");
  EXPECT_EQ(requestFieldError(place, json{{"x", 1}}), "'y' is required");
  EXPECT_NE(requestFieldError(place, json{{"x", "left"}, {"y", 1}}).find("'x' must be a number"), std::string::npos);
  EXPECT_NE(requestFieldError(place, json{{"x", 1}, {"y", 1}, {"append", 1}}).find("true or false"), std::string::npos);
  EXPECT_EQ(requestFieldError(place, json{{"x", 1}, {"y", 1}, {"unknown", "kept"}}), "") << "unknown fields are left alone";
  const CommandSpec& adjust = *findCommand("roi.adjust");
  EXPECT_EQ(requestFieldError(adjust, json::parse(R"({"index":18446744073709551615})")), "");
  EXPECT_NE(requestFieldError(adjust, json{{"index", 0.5}}).find("integer"), std::string::npos);
  EXPECT_NE(requestFieldError(adjust, json{{"move", {1, 2}}}).find("[x, y, z]"), std::string::npos);
  EXPECT_NE(requestFieldError(*findCommand("model.save"), json{{"name", 5}}).find("must be a string"), std::string::npos);
  EXPECT_NE(requestFieldError(*findCommand("roi.set"), json{{"rois", "x"}}).find("JSON"), std::string::npos);
}

}  // namespace
}  // namespace diminish::daemon
