#include "dsmloop/util/options_io.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace dsmloop {

namespace detail {
void checkKnownKeys(const nlohmann::json& j, const std::vector<std::string>& keys,
                    const std::string& prefix) {
  for (auto it = j.begin(); it != j.end(); ++it) {
    if (std::find(keys.begin(), keys.end(), it.key()) == keys.end()) {
      const std::string full = prefix.empty() ? it.key() : prefix + "." + it.key();
      throw InputError("unknown option '" + full + "'");
    }
  }
}
}  // namespace detail

namespace {
nlohmann::json yamlToJson(const YAML::Node& n, const std::string& where) {
  switch (n.Type()) {
    case YAML::NodeType::Null:
    case YAML::NodeType::Undefined:
      return nullptr;
    case YAML::NodeType::Sequence: {
      nlohmann::json a = nlohmann::json::array();
      for (const auto& e : n) a.push_back(yamlToJson(e, where));
      return a;
    }
    case YAML::NodeType::Map: {
      nlohmann::json o = nlohmann::json::object();
      for (const auto& kv : n) {
        const std::string key = kv.first.as<std::string>();
        o[key] = yamlToJson(kv.second, where.empty() ? key : where + "." + key);
      }
      return o;
    }
    case YAML::NodeType::Scalar: {
      const std::string s = n.Scalar();
      try {
        (void)nlohmann::json(s).dump();  // options are written back (config.yaml): text must be UTF-8
      } catch (const nlohmann::json::exception&) {
        throw InputError("option " + where + ": value is not valid UTF-8 text");
      }
      if (n.Tag() == "!") return s;  // quoted string
      if (s == "true" || s == "True" || s == "yes") return true;
      if (s == "false" || s == "False" || s == "no") return false;
      if (s == "nan" || s == ".nan" || s == "NaN" || s == ".NaN" || s == "inf" || s == ".inf")
        throw InputError("option " + where + ": value '" + s + "' is not finite");
      // integer?
      {
        std::istringstream is(s);
        long long v;
        if (is >> v && is.eof()) return v;
      }
      {
        std::istringstream is(s);
        double v;
        if (is >> v && is.eof()) {
          if (!std::isfinite(v)) throw InputError("option " + where + ": value is not finite");
          return v;
        }
      }
      return s;
    }
  }
  return nullptr;
}

void emitYaml(const nlohmann::json& j, int indent, std::ostringstream& os) {
  const std::string pad(indent, ' ');
  for (auto it = j.begin(); it != j.end(); ++it) {
    if (it->is_object()) {
      os << pad << it.key() << ":\n";
      emitYaml(*it, indent + 2, os);
    } else if (it->is_array()) {
      os << pad << it.key() << ": " << it->dump() << "\n";
    } else {
      os << pad << it.key() << ": " << it->dump() << "\n";
    }
  }
}
}  // namespace

nlohmann::json loadYamlFile(const std::string& path) {
  if (!std::filesystem::exists(path)) throw InputError(path, "file not found");
  std::ifstream f(path, std::ios::binary);
  if (!f) throw InputError(path, "cannot open file");
  std::ostringstream ss;
  ss << f.rdbuf();
  if (f.bad()) throw InputError(path, "cannot read file");
  return parseYaml(ss.str(), path);
}

nlohmann::json parseYaml(const std::string& text, const std::string& path) {
  try {
    const YAML::Node root = YAML::Load(text);
    if (!root || root.IsNull()) return nlohmann::json::object();
    if (!root.IsMap()) throw InputError(path, "expected a YAML mapping at the top level");
    return yamlToJson(root, "");
  } catch (const YAML::Exception& e) {
    throw InputError(path, std::string("invalid YAML: ") + e.what());
  } catch (const InputError& e) {
    const std::string w = e.what();
    if (w.rfind(path, 0) == 0) throw;
    throw InputError(path, w);
  }
}

std::string jsonToYaml(const nlohmann::json& j) {
  std::ostringstream os;
  emitYaml(j, 0, os);
  return os.str();
}

}  // namespace dsmloop
