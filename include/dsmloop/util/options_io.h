#pragma once
// Reading and writing option structs (see options.h) as JSON and YAML.
// Unknown keys in a file are an error (a typo must not be silently ignored).
#include <nlohmann/json.hpp>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <type_traits>
#include <vector>

#include "dsmloop/util/error.h"

namespace dsmloop {

namespace detail {
/// Whether the JSON number `v` is representable as F: a whole number in range for an integer F, a
/// finite number within range for a floating-point F (converting one that is not is undefined
/// behaviour; a fuzzed config found `queue_capacity: 2555...5`).
template <class F>
bool numberFits(const nlohmann::json& v) {
  static_assert(std::is_arithmetic_v<F> && !std::is_same_v<F, bool>);
  using L = std::numeric_limits<F>;
  if constexpr (std::is_integral_v<F>) {
    if (v.is_number_unsigned()) return v.get<uint64_t>() <= static_cast<uint64_t>(L::max());
    if (v.is_number_integer()) {
      const int64_t x = v.get<int64_t>();
      if (x < 0) return std::is_signed_v<F> && x >= static_cast<int64_t>(L::min());
      return static_cast<uint64_t>(x) <= static_cast<uint64_t>(L::max());
    }
    const double d = v.get<double>();  // min is 0 or a power of two, max + 1 one: both exact
    return d == std::floor(d) && d >= static_cast<double>(L::min()) && d < static_cast<double>(L::max()) + 1.0;
  } else {
    const double d = v.get<double>();
    return std::isfinite(d) && std::abs(d) <= static_cast<double>(L::max());
  }
}

/// Throws InputError naming option `full` when the number `v` does not fit F (numberFits).
template <class F>
void requireFits(const nlohmann::json& v, const std::string& full) {
  if (!numberFits<F>(v))
    throw InputError("option " + full + ": " + v.dump() + " is out of range" +
                     (std::is_integral_v<F> ? " or not a whole number" : ""));
}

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
          requireFits<F>(value, full);
        } else if constexpr (requires { typename F::value_type; } &&
                             std::is_arithmetic_v<typename F::value_type> &&
                             !std::is_same_v<typename F::value_type, char>) {
          using E = typename F::value_type;  // a list of numbers
          if constexpr (!std::is_same_v<E, bool>)
            if (value.is_array())
              for (const nlohmann::json& e : value)
                if (e.is_number()) requireFits<E>(e, full);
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
