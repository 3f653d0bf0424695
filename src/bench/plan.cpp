#include "dsmloop/bench/plan.h"
#include "dsmloop/util/atomic_file.h"

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "dsmloop/util/error.h"

namespace dsmloop::bench {
namespace fs = std::filesystem;

void writePlan(const std::string& dir, const BenchPlan& p) {
  nlohmann::json j = {{"title", p.title},     {"suite_file", p.suite_file}, {"cameras", p.cameras},
                      {"directions", p.directions}, {"runs", p.runs},       {"skipped", p.skipped}};
  j["sequences"] = nlohmann::json::array();
  for (const PlanSequence& s : p.sequences)
    j["sequences"].push_back({{"name", s.name}, {"dataset", s.dataset}, {"groundtruth", s.groundtruth}});
  j["methods"] = nlohmann::json::array();
  for (const PlanMethod& m : p.methods) j["methods"].push_back({{"name", m.name}, {"pattern", m.pattern}, {"loops", m.loops}});
  fs::create_directories(dir);
  writeFileAtomic((fs::path(dir) / "bench.json").string(), j.dump(2) + "\n");
}

BenchPlan readPlan(const std::string& dir) {
  const fs::path file = fs::path(dir) / "bench.json";
  std::ifstream f(file);
  if (!f) throw InputError(file.string(), "not found (not a folder written by `dsmloop bench run`)");
  try {
    const nlohmann::json j = nlohmann::json::parse(f);
    BenchPlan p;
    p.title = j.at("title").get<std::string>();
    p.suite_file = j.value("suite_file", std::string());
    p.cameras = j.at("cameras").get<std::vector<std::string>>();
    p.directions = j.at("directions").get<std::vector<std::string>>();
    p.runs = j.at("runs").get<int>();
    p.skipped = j.value("skipped", std::vector<std::string>{});
    for (const auto& s : j.at("sequences"))
      p.sequences.push_back({s.at("name").get<std::string>(), s.at("dataset").get<std::string>(), s.value("groundtruth", std::string())});
    for (const auto& m : j.at("methods"))
      p.methods.push_back({m.at("name").get<std::string>(), m.value("pattern", std::string()), m.value("loops", false)});
    return p;
  } catch (const nlohmann::json::exception& e) {
    throw InputError(file.string(), std::string("malformed: ") + e.what());
  }
}

std::vector<RunKey> planRuns(const BenchPlan& plan, const PlanMethod& method) {
  std::vector<RunKey> keys;
  for (const PlanSequence& s : plan.sequences)
    for (const std::string& c : plan.cameras)
      for (const std::string& d : plan.directions)
        for (int k = 1; k <= plan.runs; ++k) keys.push_back({method.name, s.name, c, d, k});
  return keys;
}

PlanMethod parseMethodSpec(const std::string& spec) {
  const size_t eq = spec.find('=');
  if (eq == std::string::npos || eq == 0 || eq + 1 == spec.size())
    throw InputError("--method '" + spec + "': expected NAME=PATTERN, e.g. orbslam3=results/{seq}_{camera}_{dir}_{run}.txt");
  PlanMethod m;
  m.name = spec.substr(0, eq);
  m.pattern = spec.substr(eq + 1);
  if (m.name.find_first_of("/ ,") != std::string::npos) throw InputError("--method '" + spec + "': the name must not contain '/', ',' or spaces");
  return m;
}

std::string expandPattern(const std::string& pattern, const RunKey& k) {
  std::string s = pattern;
  const std::pair<const char*, std::string> subs[] = {{"{seq}", k.seq}, {"{camera}", k.camera}, {"{dir}", k.dir}, {"{run}", std::to_string(k.run)}};
  for (const auto& [from, to] : subs)
    for (size_t pos; (pos = s.find(from)) != std::string::npos;) s.replace(pos, std::string(from).size(), to);
  return s;
}

}  // namespace dsmloop::bench
