#pragma once
// Reading and writing option structs (see options.h) as JSON and YAML.
// Unknown keys in a file are an error (a typo must not be silently ignored).
#include <nlohmann/json.hpp>
#include <string>
#include <type_traits>
#include <vector>

#include "dsmloop/util/error.h"

namespace dsmloop {

namespace detail {
struct ToJsonVisitor {
  nlohmann::json& j;
  template <class F>
  void operator()(const char* name, F& field) {
    if constexpr (requires { field.check(); }) {
      nlohmann::json sub = nlohmann::json::object();
      ToJsonVisitor v{sub};
      field.visit(v);
      j[name] = sub;
    } else {
      j[name] = field;
    }
  }
};

struct FromJsonVisitor {
  const nlohmann::json& j;
  std::string prefix;
  template <class F>
  void operator()(const char* name, F& field) {
    if (!j.contains(name)) return;
    const nlohmann::json& value = j.at(name);
    const std::string full = prefix.empty() ? std::string(name) : prefix + "." + name;
    if constexpr (requires { field.check(); }) {
      if (!value.is_object()) throw InputError("option " + full + ": expected a mapping");
      FromJsonVisitor v{value, full};
      field.visit(v);
    } else {
      try {
        if constexpr (std::is_same_v<F, bool>) {
          if (!value.is_boolean()) throw InputError("option " + full + ": expected true or false");
        } else if constexpr (std::is_arithmetic_v<F>) {
          if (!value.is_number()) throw InputError("option " + full + ": expected a number");
        }
        field = value.get<F>();
      } catch (const nlohmann::json::exception&) {
        throw InputError("option " + full + ": value of the wrong type");
      }
    }
  }
};

struct KeyCollector {
  std::vector<std::string>& keys;
  template <class F>
  void operator()(const char* name, F&) { keys.emplace_back(name); }
};

void checkKnownKeys(const nlohmann::json& j, const std::vector<std::string>& keys,
                    const std::string& prefix);

template <class T>
void checkKeysRecursive(const nlohmann::json& j, T& o, const std::string& prefix);

struct RecurseVisitor {
  const nlohmann::json& j;
  const std::string& prefix;
  template <class F>
  void operator()(const char* name, F& field) {
    if constexpr (requires { field.check(); }) {
      if (j.contains(name) && j.at(name).is_object())
        checkKeysRecursive(j.at(name), field, prefix.empty() ? std::string(name) : prefix + "." + name);
    }
  }
};

template <class T>
void checkKeysRecursive(const nlohmann::json& j, T& o, const std::string& prefix) {
  std::vector<std::string> keys;
  KeyCollector kc{keys};
  o.visit(kc);
  checkKnownKeys(j, keys, prefix);
  RecurseVisitor rec{j, prefix};
  o.visit(rec);
}
}  // namespace detail

template <class T>
nlohmann::json optionsToJson(const T& options) {
  nlohmann::json j = nlohmann::json::object();
  detail::ToJsonVisitor v{j};
  const_cast<T&>(options).visit(v);
  return j;
}

/// Overwrites the fields present in j; unknown keys and wrong types throw InputError. Calls check().
template <class T>
void optionsFromJson(const nlohmann::json& j, T& options) {
  if (!j.is_object()) throw InputError("options: expected a mapping at the top level");
  detail::checkKeysRecursive(j, options, "");
  detail::FromJsonVisitor v{j, ""};
  options.visit(v);
  options.check();
}

/// Reads a YAML file into JSON. Throws InputError naming the file on any problem.
nlohmann::json loadYamlFile(const std::string& path);
/// The same for YAML text; `source` names it in error messages.
nlohmann::json parseYaml(const std::string& text, const std::string& source);
/// Renders JSON as YAML text (block style).
std::string jsonToYaml(const nlohmann::json& j);

template <class T>
void loadOptionsFile(const std::string& path, T& options) {
  const nlohmann::json j = loadYamlFile(path);
  try {
    optionsFromJson(j, options);
  } catch (const InputError& e) {
    throw InputError(path, e.what());
  }
}

}  // namespace dsmloop
