#include "dsmloop/bench/suite.h"

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <set>

#include "dsmloop/util/error.h"
#include "dsmloop/util/options_io.h"

namespace dsmloop::bench {
namespace fs = std::filesystem;

namespace {

const char* const kTopKeys[] = {"name", "description", "root", "cameras", "sequences"};
const char* const kSequenceKeys[] = {"name", "path", "groundtruth", "synth"};

template <size_t N>
void checkKeys(const nlohmann::json& j, const char* const (&known)[N], const std::string& where) {
  for (auto it = j.begin(); it != j.end(); ++it)
    if (std::find_if(std::begin(known), std::end(known), [&](const char* k) { return it.key() == k; }) == std::end(known)) {
      std::string list;
      for (const char* k : known) list += std::string(list.empty() ? "" : ", ") + k;
      throw InputError("unknown key '" + where + it.key() + "' (expected " + list + ")");
    }
}

std::string stringField(const nlohmann::json& j, const char* key, const std::string& where) {
  if (!j.contains(key) || j.at(key).is_null()) return "";
  const nlohmann::json& v = j.at(key);
  if (v.is_string()) return v.get<std::string>();
  if (v.is_number_integer()) return std::to_string(v.get<long long>());  // e.g. a sequence named 00
  throw InputError("'" + where + key + "': expected a string");
}

/// Expands variables in every string of a JSON value (the synth block).
nlohmann::json expandAll(const nlohmann::json& j, const std::map<std::string, std::string>& vars, const std::string& where) {
  if (j.is_string()) return expandVariables(j.get<std::string>(), vars, where);
  nlohmann::json out = j;
  if (j.is_object())
    for (auto it = j.begin(); it != j.end(); ++it) out[it.key()] = expandAll(*it, vars, where + "." + it.key());
  else if (j.is_array())
    for (size_t i = 0; i < j.size(); ++i) out[i] = expandAll(j[i], vars, where);
  return out;
}

std::string joinRoot(const std::string& root, const std::string& path) {
  if (path.empty()) return root;
  if (fs::path(path).is_absolute() || root.empty()) return path;
  return (fs::path(root) / path).lexically_normal().string();
}

Suite parseSuite(const nlohmann::json& j, const std::string& file, const SuiteVariables& vars) {
  checkKeys(j, kTopKeys, "");
  Suite s;
  s.file = file;
  s.name = stringField(j, "name", "");
  if (s.name.empty()) s.name = fs::path(file).stem().string();
  s.description = stringField(j, "description", "");
  std::map<std::string, std::string> v{{"shared", vars.shared}};
  s.root = vars.root_override.empty() ? expandVariables(stringField(j, "root", ""), v, "root") : vars.root_override;
  v["root"] = s.root;

  if (!j.contains("cameras")) s.cameras = {"left"};
  else if (!j.at("cameras").is_array() || j.at("cameras").empty()) throw InputError("'cameras': expected a list such as [left, right]");
  else
    for (const auto& c : j.at("cameras")) {
      if (!c.is_string()) throw InputError("'cameras': expected left or right");
      cameraIndex(c.get<std::string>());
      s.cameras.push_back(c.get<std::string>());
    }

  if (!j.contains("sequences")) throw InputError("no 'sequences' list");
  const nlohmann::json& seqs = j.at("sequences");
  if (!seqs.is_array()) throw InputError("'sequences': expected a list");
  if (seqs.empty()) throw InputError("'sequences' is empty");
  std::set<std::string> names;
  for (size_t i = 0; i < seqs.size(); ++i) {
    const nlohmann::json& q = seqs[i];
    const std::string where = "sequences[" + std::to_string(i) + "].";
    if (!q.is_object()) throw InputError("'" + where.substr(0, where.size() - 1) + "': expected a mapping with a name");
    checkKeys(q, kSequenceKeys, where);
    SuiteSequence seq;
    seq.name = stringField(q, "name", where);
    if (seq.name.empty()) throw InputError("'" + where + "name' is missing");
    if (seq.name.find('/') != std::string::npos) throw InputError("'" + where + "name' must not contain '/'");
    if (!names.insert(seq.name).second) throw InputError("sequence '" + seq.name + "' is listed twice");
    const std::string path = expandVariables(stringField(q, "path", where), v, where + "path");
    seq.path = joinRoot(s.root, path.empty() ? seq.name : path);
    const std::string gt = expandVariables(stringField(q, "groundtruth", where), v, where + "groundtruth");
    if (!gt.empty()) seq.groundtruth = joinRoot(s.root, gt);
    if (q.contains("synth") && !q.at("synth").is_null()) {
      if (!q.at("synth").is_object()) throw InputError("'" + where + "synth': expected a mapping (dsmloop synth options)");
      seq.synth_yaml = jsonToYaml(expandAll(q.at("synth"), v, where + "synth"));
    }
    s.sequences.push_back(std::move(seq));
  }
  return s;
}

}  // namespace

SuiteVariables defaultSuiteVariables(const std::string& source_dir) {
  SuiteVariables v;
  const char* env = std::getenv("DSMLOOP_SHARED_DATA");
  v.shared = env && *env ? std::string(env) : (fs::path(source_dir) / ".." / "shared" / "data").lexically_normal().string();
  return v;
}

std::string expandVariables(const std::string& text, const std::map<std::string, std::string>& vars,
                            const std::string& where) {
  std::string out;
  size_t i = 0;
  while (i < text.size()) {
    const size_t start = text.find("${", i);
    if (start == std::string::npos) {
      out += text.substr(i);
      break;
    }
    out += text.substr(i, start - i);
    const size_t end = text.find('}', start);
    if (end == std::string::npos) throw InputError("'" + where + "': unterminated ${ in '" + text + "'");
    std::string name = text.substr(start + 2, end - start - 2);
    std::string fallback;
    bool has_fallback = false;
    if (const size_t d = name.find(":-"); d != std::string::npos) {
      fallback = name.substr(d + 2), name = name.substr(0, d), has_fallback = true;
    }
    std::string value;
    if (auto it = vars.find(name); it != vars.end()) value = it->second;
    else if (const char* env = std::getenv(name.c_str())) value = env;
    if (value.empty()) {
      if (!has_fallback) throw InputError("'" + where + "': variable ${" + name + "} is not set");
      value = fallback;
    }
    out += value;
    i = end + 1;
  }
  return out;
}

std::vector<std::string> shippedSuites(const std::string& source_dir) {
  std::vector<std::string> names;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(fs::path(source_dir) / "bench" / "suites", ec))
    if (e.path().extension() == ".yaml") names.push_back(e.path().stem().string());
  std::sort(names.begin(), names.end());
  return names;
}

std::string findSuiteFile(const std::string& name_or_path, const std::string& source_dir) {
  const fs::path p(name_or_path);
  const bool is_path = name_or_path.find('/') != std::string::npos || p.extension() == ".yaml" || p.extension() == ".yml";
  if (is_path) {
    if (!fs::is_regular_file(p)) throw InputError(name_or_path, "suite file not found");
    return name_or_path;
  }
  const fs::path f = fs::path(source_dir) / "bench" / "suites" / (name_or_path + ".yaml");
  if (fs::is_regular_file(f)) return f.string();
  if (fs::is_regular_file(p)) return name_or_path;
  std::string list;
  for (const auto& n : shippedSuites(source_dir)) list += (list.empty() ? "" : ", ") + n;
  throw InputError("suite '" + name_or_path + "' not found (shipped suites: " + list + "; or give a path to a .yaml file)");
}

Suite loadSuite(const std::string& file, const SuiteVariables& vars) {
  const nlohmann::json j = loadYamlFile(file);
  try {
    return parseSuite(j, file, vars);
  } catch (const InputError& e) {
    throw InputError(file, e.what());
  }
}

std::vector<SuiteSequence> selectSequences(const Suite& suite, const std::vector<std::string>& only) {
  for (const std::string& n : only)
    if (std::none_of(suite.sequences.begin(), suite.sequences.end(), [&](const SuiteSequence& q) { return q.name == n; }))
      throw InputError(suite.file, "--only: no sequence named '" + n + "'");
  std::vector<SuiteSequence> out;
  for (const SuiteSequence& q : suite.sequences)
    if (only.empty() || std::find(only.begin(), only.end(), q.name) != only.end()) out.push_back(q);
  return out;
}

int cameraIndex(const std::string& camera) {
  if (camera == "left") return 0;
  if (camera == "right") return 1;
  throw InputError("camera '" + camera + "': expected left (cam0) or right (cam1)");
}

}  // namespace dsmloop::bench
