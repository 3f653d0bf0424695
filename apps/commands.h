#pragma once
// Subcommand registry of the dsmloop program. Each apps/cmd_<name>.cpp registers itself:
//
//   static const bool registered = dsmloop::app::registerCommand(
//       "eval", [](CLI::App& root, int& exit_code) { auto* cmd = root.add_subcommand(...); ... });
//
// A subcommand's callback stores its exit code in exit_code. Throw dsmloop::InputError for bad
// input: main() prints it as one line and exits with 2.
#include <CLI/CLI.hpp>
#include <functional>
#include <string>

namespace dsmloop::app {

using CommandFactory = std::function<void(CLI::App& root, int& exit_code)>;

/// Registers a subcommand factory; returns true so it can initialise a static.
bool registerCommand(const std::string& name, CommandFactory factory);

}  // namespace dsmloop::app
