#pragma once
// The methods `dsmloop bench run` compares: named configurations of `dsmloop run` (one table).
#include <string>
#include <vector>

namespace dsmloop::bench {

struct Preset {
  const char* name;
  const char* description;
  bool corners;       ///< --corners on|off
  bool loop_closure;  ///< --loop on|off; needs a `dsmloop run` that has --loop
};

/// All presets, in report order: dsm, dsm-corner, dsm-loop.
const std::vector<Preset>& presets();
/// Throws InputError for an unknown name (listing the known ones).
const Preset& findPreset(const std::string& name);

/// Whether the preset can run with a `dsmloop run` that has (or lacks) the --loop option: a
/// preset with loop closure needs it; the others run either way.
bool presetAvailable(const Preset& p, bool run_has_loop);
/// Why it cannot run ("" when available).
std::string presetUnavailableReason(const Preset& p, bool run_has_loop);

/// The `dsmloop run` arguments of a preset: --corners on|off, and --loop on|off when run has it.
std::vector<std::string> presetRunArgs(const Preset& p, bool run_has_loop);

/// Whether the help text of `dsmloop run --help` lists a --loop option.
bool helpHasLoopOption(const std::string& run_help);

}  // namespace dsmloop::bench
