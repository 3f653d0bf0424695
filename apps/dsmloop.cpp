// dsmloop: monocular direct visual SLAM with a global map and loop closure.
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <cstdio>
#include <map>

#include "commands.h"
#include "dsmloop/util/error.h"
#include "dsmloop/version.h"

namespace dsmloop::app {
namespace {
std::map<std::string, CommandFactory>& registry() {
  static std::map<std::string, CommandFactory> r;
  return r;
}
}  // namespace

bool registerCommand(const std::string& name, CommandFactory factory) {
  registry()[name] = std::move(factory);
  return true;
}
}  // namespace dsmloop::app

int main(int argc, char** argv) {
  auto logger = spdlog::stderr_color_mt("dsmloop");
  spdlog::set_default_logger(logger);
  spdlog::set_pattern("[%H:%M:%S.%e] [%^%l%$] %v");

  CLI::App app{"dsmloop " DSMLOOP_VERSION_STRING
               " - monocular direct visual SLAM with a global map and loop closure"};
  app.require_subcommand(1);
  app.set_version_flag("--version", DSMLOOP_VERSION_STRING);
  std::string log_level = "info";
  app.add_option("--log-level", log_level, "trace|debug|info|warn|error|off")
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error", "off"}));
  app.parse_complete_callback([&]() { spdlog::set_level(spdlog::level::from_str(log_level)); });

  int exit_code = 0;
  for (auto& [name, factory] : dsmloop::app::registry()) factory(app, exit_code);

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int rc = app.exit(e);
    return rc == 0 ? 0 : dsmloop::kExitBadInput;
  } catch (const dsmloop::InputError& e) {
    std::fprintf(stderr, "dsmloop: error: %s\n", e.what());
    return dsmloop::kExitBadInput;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "dsmloop: internal error: %s\n", e.what());
    return dsmloop::kExitFailure;
  }
  return exit_code;
}
