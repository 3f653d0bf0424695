#pragma once
// Benchmark suites (bench/suites/NAME.yaml): a named list of dataset folders, the cameras they
// have, and optionally the `dsmloop synth` configuration that renders each one. See docs/bench.md.
#include <map>
#include <string>
#include <vector>

namespace dsmloop::bench {

struct SuiteSequence {
  std::string name;
  std::string path;         ///< dataset folder, resolved (root joined, variables expanded)
  std::string groundtruth;  ///< explicit ground-truth file ("" : the dataset's own, per camera)
  std::string synth_yaml;   ///< the synth block as YAML text, variables expanded ("" : none)
};

struct Suite {
  std::string file;  ///< the YAML file it was read from
  std::string name, description;
  std::string root;                  ///< resolved folder holding the sequences
  std::vector<std::string> cameras;  ///< "left" and/or "right"
  std::vector<SuiteSequence> sequences;
};

/// Variables of a suite file: `${shared}`, `${root}`, and any environment variable; `${NAME:-x}`
/// gives x when NAME is unset or empty.
struct SuiteVariables {
  std::string shared;  ///< env DSMLOOP_SHARED_DATA, else <source dir>/../shared/data
  std::string root_override;  ///< --root DIR ("" : the file's root)
};
/// The default variables for a program built from source_dir.
SuiteVariables defaultSuiteVariables(const std::string& source_dir);

/// Expands `${name}` and `${name:-default}` in text. vars are looked up first, then the
/// environment. Throws InputError(where, ...) for an unset variable without a default or an
/// unterminated `${`.
std::string expandVariables(const std::string& text, const std::map<std::string, std::string>& vars,
                            const std::string& where);

/// A suite name ("euroc") is looked up as <source_dir>/bench/suites/<name>.yaml; anything with a
/// '/' or ending in .yaml/.yml is a path. Throws InputError when the file does not exist (listing
/// the shipped suites).
std::string findSuiteFile(const std::string& name_or_path, const std::string& source_dir);

/// Reads and checks a suite file. Throws InputError naming the file for YAML errors, unknown
/// keys, missing or empty `sequences`, a sequence without a name, duplicate names, unknown
/// cameras, or bad variables.
Suite loadSuite(const std::string& file, const SuiteVariables& vars);

/// The sequences named in only (all when only is empty), in the suite's order. Throws InputError
/// for a name the suite does not have.
std::vector<SuiteSequence> selectSequences(const Suite& suite, const std::vector<std::string>& only);

/// The names of the shipped suites (bench/suites/*.yaml), sorted.
std::vector<std::string> shippedSuites(const std::string& source_dir);

/// Camera index of a camera name: left = 0 (cam0), right = 1. Throws InputError otherwise.
int cameraIndex(const std::string& camera);

}  // namespace dsmloop::bench
