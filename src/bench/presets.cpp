#include "dsmloop/bench/presets.h"

#include <regex>

#include "dsmloop/util/error.h"

namespace dsmloop::bench {

const std::vector<Preset>& presets() {
  static const std::vector<Preset> table = {
      {"dsm", "DSM: direct odometry with the global map, FAST corners off, loop closure off", false, false},
      {"dsm-corner", "dsm with FAST corners in the point selection, loop closure off", true, false},
      {"dsm-loop", "dsm-corner with loop closure (needs `dsmloop run --loop`)", true, true},
  };
  return table;
}

const Preset& findPreset(const std::string& name) {
  for (const Preset& p : presets())
    if (name == p.name) return p;
  std::string list;
  for (const Preset& p : presets()) list += std::string(list.empty() ? "" : ", ") + p.name;
  throw InputError("preset '" + name + "': unknown (known: " + list + ")");
}

bool presetAvailable(const Preset& p, bool run_has_loop) { return !p.loop_closure || run_has_loop; }

std::string presetUnavailableReason(const Preset& p, bool run_has_loop) {
  return presetAvailable(p, run_has_loop) ? "" : "this dsmloop binary has no loop closure (run --loop)";
}

std::vector<std::string> presetRunArgs(const Preset& p, bool run_has_loop) {
  std::vector<std::string> a = {"--corners", p.corners ? "on" : "off"};
  if (run_has_loop) a.insert(a.end(), {"--loop", p.loop_closure ? "on" : "off"});
  return a;
}

bool helpHasLoopOption(const std::string& run_help) {
  static const std::regex loop_option(R"((^|[\s,])--loop\b(?!-))");
  return std::regex_search(run_help, loop_option);
}

}  // namespace dsmloop::bench
